#!/usr/bin/env bash
# stamp.sh LOG CPUCSV OUT: each new "eigs:" line of LOG with the UTC time and the last CPU sample
log=$1; cpu=$2; out=$3; seen=0
echo "utc,cpu_s_last_sample,line" > "$out"
while true; do
  n=$(grep -c "eigs:" "$log")
  if (( n > seen )); then
    grep "eigs:" "$log" | tail -n $((n - seen)) | while read -r l; do echo "$(date -u +%T),$(tail -1 "$cpu" | cut -d, -f3),\"$l\"" >> "$out"; done
    seen=$n
  fi
  sleep 3
done
