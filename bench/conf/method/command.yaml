# An outside program, run once per trial (bench/command.py; docs/comparing.md, "A method in
# another language"): it reads the trial's sequence file {input} and writes {output}.
_target_: bench.command.Command
command: ???              # e.g. 'method.command="./my_program {input} {output}"'
camera: none              # what it needs: none, principal_point or intrinsics
accepts_missing: false    # true: it takes tracks with NaN (unseen) entries
perspective: false        # true: its R, t with the sequence's K are a perspective camera
exact_model: perspective  # the conformance kit: whose noise-free images it must get exactly
expected_failures: {}     # the conformance kit: {check name: reason}
