"""Instructions per function of a firmware run in QEMU.

Usage: mkfifo /tmp/trace; python3 firmware-example/profile.py ELF /tmp/trace &
       INFEAT_QEMU_TRACE=/tmp/trace infeat-sim hil --target qemu --max-steps 100
Reads QEMU's `-d in_asm,exec,nochain` log (each translated block's
instructions, then every block executed) and prints each function's share.
"""
import sys, re, bisect, subprocess, collections
elf, log = sys.argv[1], sys.argv[2]
syms = []
for line in subprocess.run(['llvm-nm', '-C', '--defined-only', '-n', elf], capture_output=True, text=True).stdout.splitlines():
    parts = line.split(' ', 2)
    if len(parts) == 3 and parts[1] in 'tTwW':
        syms.append((int(parts[0], 16) & ~1, parts[2]))
addrs = [a for a, _ in syms]
def fn(pc):
    i = bisect.bisect_right(addrs, pc) - 1
    return syms[i][1] if i >= 0 else '?'
# A guest address can be translated more than once, and the translations
# differ in length (icount ends a block early where its budget runs out),
# so a block's size is keyed by its translation's host address: an `IN:`
# listing belongs to the first block executed at its address after it.
size = {}
count = collections.Counter()
cur = None; n = 0; pending = None
trace = re.compile(r'Trace \d+: (\S+) \[[0-9a-f]+/([0-9a-f]+)/')
insn = re.compile(r'^0x([0-9a-f]{8}):')
with open(log, errors='replace') as f:
    for line in f:
        m = trace.match(line)
        if m:
            if cur is not None:
                pending = (cur, n); cur = None
            host, pc = m.group(1), int(m.group(2), 16)
            if pending is not None and pending[0] == pc:
                size[host] = pending[1]; pending = None
            count[(host, pc)] += 1
            continue
        if line.startswith('IN:'):
            cur = None; n = 0
            continue
        m = insn.match(line)
        if m:
            if cur is None: cur = int(m.group(1), 16)
            n += 1
per = collections.Counter()
for (host, pc), c in count.items():
    per[fn(pc)] += c * size.get(host, 0)
total = sum(per.values())
print('total instructions', total)
for name, v in per.most_common(45):
    print(f'{v/total*100:6.2f}% {v:>12} {name[:140]}')
