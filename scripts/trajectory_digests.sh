#!/bin/sh
# The sha256 of trajectory.csv of a lockstep run of each named scenario, in sha256sum's format,
# with the commit it was made from. A restructuring that keeps behaviour keeps these digests:
#   scripts/trajectory_digests.sh > docs/trajectory-digests.txt   (before)
#   scripts/trajectory_digests.sh | diff docs/trajectory-digests.txt -   (after)
# Uses target/release/executive (build it first). Lockstep runs are deterministic on one machine;
# another CPU may pick other libm code paths, so compare digests made on the same machine.
set -eu
cd "$(dirname "$0")/.."
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
echo "# lockstep trajectory.csv digests; made from $(git describe --always --dirty)"
for s in paper-ideal puma-eye-in-hand ur5-eye-in-hand panda-eye-in-hand puma-heavy-payload; do
    ./target/release/executive run "scenarios/$s.toml" --mode lockstep --out "$out/$s" --quiet \
        > "$out/$s.log" 2>&1 || { echo "$s: run failed" >&2; cat "$out/$s.log" >&2; exit 1; }
    (cd "$out" && sha256sum "$s/trajectory.csv")
done
