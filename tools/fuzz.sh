#!/usr/bin/env bash
# The fuzzing campaign (make fuzz): every cargo-fuzz target for FUZZ_SECONDS each (600), from
# its committed seeds (fuzz/seeds/<target>) and the corpus grown so far (fuzz/corpus/<target>,
# git-ignored), unicalib's crates with overflow checks and debug assertions (fuzz/Cargo.toml)
# so that an integer overflow is a crash too. First it
# replays fuzz/regressions/<target>/, every input that once crashed a target. A crash stops
# its target and leaves the input in fuzz/artifacts/<target>/. Figures go to
# out/fuzz/summary.jsonl (one line per target run) and each target's log to out/fuzz/<t>.log.
# FUZZ_TARGETS picks targets (default: all).
set -uo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
secs="${FUZZ_SECONDS:-600}"
targets="${FUZZ_TARGETS:-gltf kitti_bin kitti_text depth safetensors toml_config}"
out="$root/out/fuzz"
mkdir -p "$out"
cd "$root/fuzz"
if ! cargo +nightly fuzz --version >/dev/null 2>&1; then
    echo "make fuzz needs a nightly toolchain and cargo-fuzz:" >&2
    echo "  rustup toolchain install nightly && cargo install cargo-fuzz" >&2
    exit 1
fi
cargo +nightly fuzz build -O || exit 1
failed=0
# Every input that once crashed a target (fuzz/regressions/<target>/) must run clean first.
for t in $targets; do
    [ -d "regressions/$t" ] || continue
    if ! cargo +nightly fuzz run -O "$t" regressions/$t/* > "$out/$t.regressions.log" 2>&1; then
        echo "a regression input crashes $t again: out/fuzz/$t.regressions.log" >&2
        failed=1
    fi
done
for t in $targets; do
    mkdir -p "corpus/$t" "artifacts/$t"
    max_len=4096
    [ "$t" = gltf ] && max_len=65536
    echo "fuzzing $t for $secs s (log: out/fuzz/$t.log)"
    start=$(date +%s)
    cargo +nightly fuzz run -O "$t" "corpus/$t" "seeds/$t" -- \
        -max_total_time="$secs" -max_len="$max_len" -timeout=10 -rss_limit_mb=2048 \
        -print_final_stats=1 > "$out/$t.log" 2>&1
    rc=$?
    end=$(date +%s)
    execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$out/$t.log" | grep -o '[0-9]*$' | tail -1)
    rss=$(grep -o 'stat::peak_rss_mb: *[0-9]*' "$out/$t.log" | grep -o '[0-9]*$' | tail -1)
    last=$(grep -E '#[0-9]+.*cov: ' "$out/$t.log" | tail -1)
    cov=$(echo "$last" | grep -o 'cov: [0-9]*' | grep -o '[0-9]*')
    ft=$(echo "$last" | grep -o 'ft: [0-9]*' | grep -o '[0-9]*')
    corp=$(echo "$last" | grep -o 'corp: [0-9]*' | grep -o '[0-9]*')
    crashes=$(ls "artifacts/$t" | wc -l)
    printf '{"target":"%s","seconds":%d,"executions":%s,"edges_covered":%s,"features":%s,"corpus":%s,"peak_rss_mb":%s,"exit":%d,"artifacts":%d}\n' \
        "$t" $((end - start)) "${execs:-0}" "${cov:-0}" "${ft:-0}" "${corp:-0}" "${rss:-0}" "$rc" "$crashes" \
        | tee -a "$out/summary.jsonl"
    [ "$rc" -ne 0 ] && failed=1
done
exit $failed
