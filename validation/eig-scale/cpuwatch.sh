#!/usr/bin/env bash
# cpuwatch.sh PATTERN OUT: every 15 s, the UTC time, wall seconds, CPU seconds (user+sys, all
# threads) and resident MB of the lamina process whose command line contains PATTERN
pat=$1; out=$2; tck=$(getconf CLK_TCK); p=""
while [[ -z $p ]]; do
  for q in $(pgrep -f -- "$pat"); do
    # the lamina process itself (its program name starts with "lamina"), not time, nice or tee
    c=$(tr '\0' ' ' < /proc/$q/cmdline 2>/dev/null); c=${c%% *}
    [[ ${c##*/} == lamina* ]] && p=$q
  done
  sleep 2
done
echo "utc,wall_s,cpu_s,rss_mb,load1" > "$out"
t0=$(date +%s)
while [[ -d /proc/$p ]]; do
  read -r ut st <<<"$(awk '{print $14, $15}' /proc/$p/stat 2>/dev/null)"
  rss=$(awk '/VmRSS/{print int($2/1024)}' /proc/$p/status 2>/dev/null)
  [[ -n $ut ]] && echo "$(date -u +%T),$(( $(date +%s) - t0 )),$(( (ut + st) / tck )),$rss,$(cut -d' ' -f1 /proc/loadavg)" >> "$out"
  sleep 15
done
