# Shared by the validation scripts that run `lamina continue` over a list of cases. Source it
# after setting B (the binary), W (run folders), R (results folder), T (the time prefix) and S
# (settings common to every case); then `run_continue_cases "name|args" ...`. Each case runs
# `$T $B continue --param ca <args> $S --out $W/<name>` (stdout to $W/<name>.txt, stderr to
# $W/<name>.log) and its branch.csv, branch.svg, manifest.json and both logs are copied to
# $R/<name>/. ONLY="name1 name2" runs a subset. A failed case is reported and the rest go on.
# To stop a case early, signal the lamina process itself (`pkill -TERM -f "continue .*<name>"`):
# it stops after the point in progress, marks its manifest "interrupted" and exits. A SIGTERM
# to the /usr/bin/time wrapper ends only the wrapper and leaves lamina running (checked
# 2026-12-17: the manifest stayed "running" until lamina itself got the signal).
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
