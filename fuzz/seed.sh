#!/bin/sh
# Fills fuzz/corpus/<target>/ (not committed) with seeds from the
# repository's own files: real samples, shortened where whole takes would
# slow every run, the regression corpus, and graphs built by the CLI.
# Run from anywhere; rerunning adds nothing that is already there.
set -eu
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
corpus=fuzz/corpus
for t in bvh asf amc labels graph world; do
    mkdir -p "$corpus/$t"
    cp fuzz/regressions/$t/* "$corpus/$t/"
done

cp tests/data/bvh/*.bvh "$corpus/bvh/"
cp tests/data/asf/handmade.asf samples/*/*.asf "$corpus/asf/"
for f in samples/*/*.labels; do
    cp "$f" "$corpus/labels/$(basename "$(dirname "$f")")-$(basename "$f")"
done

# AMC: a CMU take is ~350 KB; its header and first 8 frames mutate far
# faster and reach the same code. The hand-made clip moves the tiny
# skeleton, which the `#tiny` line selects (see fuzz/paths.rs).
for f in samples/cmu-16/*.amc; do
    awk '{ l = $0; sub(/\r$/, "", l) } l == "9" { exit } { print }' "$f" > "$corpus/amc/$(basename "$f" .amc)-8-frames.amc"
done
{ echo '#tiny'; cat tests/data/asf/handmade.amc; } > "$corpus/amc/tiny-handmade.amc"

# Graphs: one walk+run class from whole takes, one from a single take.
cargo build --release --quiet
cli=target/release/motioncost
$cli graph build --class s --out "$corpus/graph/walk-run.mcgraph" \
    samples/cmu-16/16_15.amc=walk samples/cmu-16/16_35.amc=run > /dev/null
$cli graph build --class d --out "$corpus/graph/dribble.mcgraph" \
    samples/cmu-06-dribble/06_02.amc > /dev/null
