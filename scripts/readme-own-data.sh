#!/usr/bin/env bash
# Runs the README's "Your own demonstrations" section as written: every ```sh and ```python
# block of that section, in order, in a scratch directory. The blocks are read from README.md
# itself, so the README and this test cannot drift apart.
#
# Two substitutions keep it cheap in CI, without changing what the commands do:
# - `cargo install --path crates/girl-cli` is not run; `girl` is the workspace's binary
#   (`cargo run -p girl-cli`);
# - `cargo run --release ...` runs in the dev profile of the workspace (the build CI already has).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
readme="$root/README.md"

python3 -c 'import numpy' 2>/dev/null || python3 -m pip install --quiet numpy

work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT

# Split the section into numbered block files: NN.sh / NN.py.
python3 - "$readme" "$work" <<'PY'
import re, sys
readme, work = sys.argv[1], sys.argv[2]
text = open(readme, encoding="utf-8").read()
start = text.index("## Your own demonstrations")
end = text.index("\n## ", start + 1)
section = text[start:end]
blocks = re.findall(r"```(sh|python)\n(.*?)```", section, flags=re.S)
if not blocks:
    sys.exit("no sh/python blocks found in the README's own-data section")
for i, (lang, body) in enumerate(blocks):
    ext = "sh" if lang == "sh" else "py"
    open(f"{work}/{i:02d}.{ext}", "w", encoding="utf-8").write(body)
print(f"{len(blocks)} blocks from README.md")
PY

cargo build --quiet --manifest-path "$root/Cargo.toml" -p girl-cli
cat > "$work/shims.sh" <<SHIMS
girl() { command cargo run --quiet --manifest-path "$root/Cargo.toml" -p girl-cli -- "\$@"; }
cargo() {
  if [ "\$1" = install ]; then
    echo "(readme-own-data: skipping 'cargo \$*'; girl is the workspace binary)"
    return 0
  fi
  local sub="\$1"; shift
  local args=()
  for a in "\$@"; do [ "\$a" = --release ] || args+=("\$a"); done
  command cargo "\$sub" --quiet --manifest-path "$root/Cargo.toml" "\${args[@]}"
}
SHIMS

cd "$work"
for block in "$work"/[0-9][0-9].*; do
  echo "== README block $(basename "$block")"
  case "$block" in
    *.sh) bash -euo pipefail -c ". '$work/shims.sh'; . '$block'" ;;
    *.py) python3 "$block" ;;
  esac
done

# What the blocks must have produced.
test -s demos.npz && test -s demos.csv && test -s policy.json && test -s result.json
python3 - <<'PY'
import json
r = json.load(open("result.json"))
w = r["weights"]
assert len(w) == 2 and all(x >= 0 for x in w) and abs(sum(w) - 1) < 1e-9, w
assert r["gamma"] == 0.9 and r["gamma_source"] == "npz", (r["gamma"], r["gamma_source"])
assert r["policy_fit"] is not None and r["policy"]["theta"], "theta was not fitted"
print("README own-data section: weights", w)
PY
echo "readme-own-data: 1 passed, 0 failed"
