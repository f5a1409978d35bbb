# The C example as a method; run from the repository root after
# `make -C examples/tomasi_kanade_c`. The keys: bench/conf/method/command.yaml.
_target_: bench.command.Command
command: examples/tomasi_kanade_c/tomasi_kanade {input} {output}
exact_model: orthographic
