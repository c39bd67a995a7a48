#!/usr/bin/env bash
# compare_sass.sh: are two builds' GPU kernels the same machine code?
#
# For a refactor of cuda/ that must not change a kernel (code moved between files, renamed
# namespaces, host code reorganised): it compares, kernel by kernel, the SASS and the resource
# use (registers, stack, shared, local and constant memory: `cuobjdump -res-usage`) of a baseline
# build's objects against a new build's, and exits 0 only when every kernel of either side is in
# the other with identical SASS (instructions and their encodings, control bits included; runs of
# white space count as one, since cuobjdump's column widths vary between objects) and identical
# resource use. One difference is not code and is reported apart: the offsets into a module's
# address table (constant bank 4, c[0x4]: where the addresses of globals and of device-runtime
# functions such as cudaGraphSetConditional lie, laid out per module), which a kernel loads with
# `MOV Rn, offset; LDC c[0x4][Rn]` and which change when kernels move between objects; they count
# as identical (exit 0), and are listed.
#
# Usage:
#   bench/compare_sass.sh [options] BASELINE.o [BASELINE2.o ...] -- NEW.o [NEW2.o ...]
# Options:
#   --arch sm_90        the architecture whose SASS is compared (default sm_90)
#   --strip NS          drop the namespace qualifier NS:: from every name (repeatable; e.g.
#                       --strip gpu, where the new build moved the code into sphcore::gpu)
#   --rename OLD=NEW    rename the identifier OLD to NEW in the baseline's names (repeatable; for a
#                       type or kernel renamed by the refactor)
#   --keep DIR          keep the normalised listings in DIR (base/ and new/, one file a kernel)
#   -v                  print the first lines of each difference
#
# How names are matched: each function's name is demangled (c++filt), anonymous namespaces (whose
# mangled names nvcc makes unique to each translation unit) and the --strip namespaces are dropped,
# the --rename pairs applied. Inside the SASS the same is done to every mangled name (calls), and
# the addresses are the offsets within the function, so a kernel's listing depends on its code
# alone, not on where it lies in its object. A kernel found in several objects of one side (a
# template both translation units instantiate) must be identical in each.
#
# Tools: cuobjdump and c++filt on PATH, or CUOBJDUMP=/path/to/cuobjdump. The CUDA toolkit of
# this machine has no cuobjdump; the PyPI wheel nvidia-cuda-cuobjdump brings one:
#   python3 -m pip install --target /some/dir nvidia-cuda-cuobjdump
#   CUOBJDUMP=/some/dir/nvidia/cu13/bin/cuobjdump bench/compare_sass.sh ...
# (its disassembler reads the objects of an older nvcc: what is compared is the same bytes).
#
# Example (the single cuda_solver.cu of before the split by stage against the split's objects, which
# moved the code into sphcore::gpu and renamed DfsphSolveState):
#   bench/compare_sass.sh --strip gpu --rename DfsphSolveState=SolveState \
#     build/base/CMakeFiles/sphcore_backends.dir/cuda/cuda_solver.cu.o -- \
#     build/cuda/CMakeFiles/sphcore_backends.dir/cuda/*.cu.o
#
# What can change a kernel that no source line of it changed: ptxas's code for a kernel can depend
# on the kernels compiled before it in the same object (the same PTX, another register
# allocation), so moving kernels between translation units wants this check too; and a device
# function's linkage is one input of the compiler's inlining (cuda/ keeps its device functions in
# anonymous namespaces, as the single translation unit had them).
set -euo pipefail

CUOBJDUMP=${CUOBJDUMP:-cuobjdump}
command -v "$CUOBJDUMP" >/dev/null || { echo "compare_sass.sh: no cuobjdump (set CUOBJDUMP): see the header" >&2; exit 2; }
command -v c++filt >/dev/null || { echo "compare_sass.sh: no c++filt (binutils)" >&2; exit 2; }

exec python3 - "$CUOBJDUMP" "$@" <<'PY'
import collections, difflib, os, re, subprocess, sys

cuobjdump, args = sys.argv[1], sys.argv[2:]
arch, strips, renames, keep, verbose = "sm_90", [], [], None, False
base, new, side = [], [], None
i = 0
while i < len(args):
    a = args[i]
    if a == "--arch": arch = args[i + 1]; i += 2; continue
    if a == "--strip": strips.append(args[i + 1]); i += 2; continue
    if a == "--rename":
        old, _, to = args[i + 1].partition("="); renames.append((old, to)); i += 2; continue
    if a == "--keep": keep = args[i + 1]; i += 2; continue
    if a == "-v": verbose = True; i += 1; continue
    if a == "--": side = new; i += 1; continue
    (base if side is None else new).append(a); i += 1
if not base or not new:
    sys.exit("usage: compare_sass.sh [options] BASELINE.o ... -- NEW.o ...")

def run(cmd, stdin=None):
    return subprocess.run(cmd, input=stdin, capture_output=True, text=True, check=True).stdout

anon = re.compile(r"\(anonymous namespace\)::")
mangled = re.compile(r"\b_Z[A-Za-z0-9_]+")
def normal_names(text, renamed):
    """Mangled names demangled (c++filt), anonymous and --strip namespaces dropped, (baseline)
    renames applied."""
    names = sorted(set(mangled.findall(text)))
    plain = run(["c++filt"], "\n".join(names) + "\n").split("\n")[:len(names)]
    table = {}
    for m, d in zip(names, plain):
        d = anon.sub("", d)
        for ns in strips:
            d = re.sub(r"\b" + re.escape(ns) + r"::", "", d)
        if renamed:
            for old, to in renames:
                d = re.sub(r"\b" + re.escape(old) + r"\b", to, d)
        table[m] = d
    return mangled.sub(lambda m: table[m.group(0)], text)

def functions(obj, renamed):
    """{name: (resource line, sass lines)} of one object's functions for `arch`, read as
    cuobjdump streams the listing (it is large: a few hundred MB for sphcore's kernels)."""
    res = {}
    name = None
    for line in normal_names(run([cuobjdump, "-res-usage", "-arch", arch, obj]), renamed).splitlines():
        m = re.match(r"\s*Function (.*):$", line)
        if m: name = m.group(1); continue
        if name is not None and "REG:" in line:
            res[name] = " ".join(line.split()); name = None
    sass = {}
    body = None
    proc = subprocess.Popen([cuobjdump, "-sass", "-arch", arch, obj], stdout=subprocess.PIPE, text=True, bufsize=1 << 20)
    for line in proc.stdout:
        s = " ".join(line.split())  # the listing's column widths vary between objects
        if not s: continue
        if "_Z" in s: s = normal_names(s, renamed)
        if s.startswith("Function : "):
            body = sass.setdefault(s[len("Function : "):], [])
            continue
        if s.startswith("...."): body = None; continue
        if body is None or s.startswith(("Fatbin", "code for", ".target", "=====", "arch =", "code version",
                                          "host =", "compile_size", "identifier", "compressed", "ptxasOptions")):
            continue
        body.append(s)
    if proc.wait(): sys.exit(f"{cuobjdump} -sass {obj} failed")
    return {n: (res.get(n, "?"), sass.get(n, []), bank4_blind(sass.get(n, []))) for n in set(res) | set(sass)}

mov_imm = re.compile(r"^(/\*[0-9a-f]+\*/ (?:@!?U?P\w+ )?MOV R(\d+), )0x([0-9a-f]+)( ; /\* 0x)([0-9a-f]{8})([0-9a-f]{8} \*/)$")
bank4_reg = re.compile(r"c\[0x4\]\[R(\d+)\]")
def bank4_blind(body):
    """The listing with the offsets into the module's address table (constant bank 4) replaced by
    a placeholder: the immediates that a later LDC reads c[0x4][R] with, and their encoding's field."""
    out = list(body)
    for i, line in enumerate(out):
        m = bank4_reg.search(line)
        if not m or "LDC" not in line: continue
        for j in range(i - 1, max(i - 64, -1), -1):
            mm = mov_imm.match(out[j])
            if mm and mm.group(2) == m.group(1):
                out[j] = mm.group(1) + "<c4>" + mm.group(4) + "<c4imm>" + mm.group(6)
                break
    return out

def side_functions(objs, renamed, label):
    out, where = {}, {}
    for obj in objs:
        for n, f in functions(obj, renamed).items():
            if n in out and out[n] != f:
                sys.exit(f"{label}: {n} differs between {where[n]} and {obj}")
            out.setdefault(n, f); where.setdefault(n, obj)
    return out, where

b, _ = side_functions(base, True, "baseline")
n, n_where = side_functions(new, False, "new")

def dump(d, sub, fs):
    os.makedirs(os.path.join(d, sub), exist_ok=True)
    for k, (name, (r, s, _)) in enumerate(sorted(fs.items())):
        with open(os.path.join(d, sub, f"{k:04d}.sass"), "w") as f:
            f.write(name + "\n" + r + "\n" + "\n".join(s) + "\n")
if keep:
    dump(keep, "base", b); dump(keep, "new", n)

only_b = sorted(set(b) - set(n)); only_n = sorted(set(n) - set(b))
res_diff, sass_diff, bank4_diff = [], [], []
for name in sorted(set(b) & set(n)):
    if b[name][0] != n[name][0]: res_diff.append(name)
    if b[name][2] != n[name][2]: sass_diff.append(name)
    elif b[name][1] != n[name][1]: bank4_diff.append(name)

per_obj = collections.Counter(n_where[k] for k in n)
print(f"baseline: {len(b)} functions in {len(base)} object(s); new: {len(n)} functions in {len(new)} object(s)")
for obj, c in sorted(per_obj.items()): print(f"  {c:5d}  {obj}")
for title, names in (("only in the baseline", only_b), ("only in the new build", only_n),
                     ("resource use differs", res_diff), ("SASS differs", sass_diff),
                     ("SASS identical but for the offsets into the module's address table (c[0x4])", bank4_diff)):
    print(f"{title}: {len(names)}")
    for name in names[:50]:
        print("  " + name)
        if title == "resource use differs": print(f"    base: {b[name][0]}\n    new:  {n[name][0]}")
        if verbose and title != "resource use differs" and not title.startswith("only"):
            k = 1 if title.startswith("SASS identical") else 2
            for l in list(difflib.unified_diff(b[name][k], n[name][k], "base", "new", lineterm="", n=1))[:20]:
                print("    " + l)
    if len(names) > 50: print(f"  ... and {len(names) - 50} more")
same = not (only_b or only_n or res_diff or sass_diff)
exact = len(set(b) & set(n)) - len(set(res_diff) | set(sass_diff) | set(bank4_diff))
print(f"identical: {exact} of {len(b)} baseline functions byte for byte, {len(bank4_diff)} more but for the "
      "address table's offsets" + ("; ALL KERNELS IDENTICAL" if same else "; DIFFERENCES FOUND"))
sys.exit(0 if same else 1)
PY
