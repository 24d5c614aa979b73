# Shared by the validation scripts that run `lamina continue` over a list of cases. Source it
# after setting B (the binary), W (run folders), R (results folder), T (the time prefix) and S
# (settings common to every case); then `run_continue_cases "name|args" ...`. Each case runs
# `$T $B continue --param ca <args> $S --out $W/<name>` (stdout to $W/<name>.txt, stderr to
# $W/<name>.log) and its branch.csv, branch.svg, manifest.json and both logs are copied to
# $R/<name>/. ONLY="name1 name2" runs a subset. A failed case is reported and the rest go on.
run_continue_cases() {
  local c name args
  for c in "$@"; do
    name=${c%%|*}; args=${c#*|}
    if [ -n "${ONLY:-}" ] && [[ " $ONLY " != *" $name "* ]]; then continue; fi
    # shellcheck disable=SC2086
    $T $B continue --param ca $args $S --out "$W/$name" > "$W/$name.txt" 2> "$W/$name.log" || echo "$name failed" >&2
    mkdir -p "$R/$name"
    cp "$W/$name/branch.csv" "$W/$name/branch.svg" "$W/$name/manifest.json" "$W/$name.txt" "$W/$name.log" "$R/$name/" || true
  done
}
