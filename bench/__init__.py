"""The harness: command line, configs, runner, scoring, statistics."""
