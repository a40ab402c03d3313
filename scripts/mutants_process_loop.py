#!/usr/bin/env python3
"""Hand-made mutants of the supervision loop (executive/src/supervisor/process_loop.rs): each
flips or drops one decision the loop carries out, runs the loop's unit tests, and says which
tests caught it (MISSED if none). The file is restored afterwards. Run from the workspace root:

    python3 scripts/mutants_process_loop.py
"""
import subprocess, sys
F='executive/src/supervisor/process_loop.rs'
orig=open(F).read()
def nth(s, a, b, n=0):
    i=-1
    for _ in range(n+1):
        i=s.index(a, i+1)
    return s[:i]+b+s[i+len(a):]
muts=[
 ("restart decision ignored", lambda s: nth(s,"Decision::Restart(_) => self.restart(slot, t, w, now)?,","Decision::Restart(_) => {}")),
 ("heartbeat back: resume flipped", lambda s: nth(s,"self.policy.decide(&Happened::Back { role }, t.restarts()) == Decision::Resume;","self.policy.decide(&Happened::Back { role }, t.restarts()) != Decision::Resume;")),
 ("rejoined: resume flipped", lambda s: nth(s,"""                    .decide(&Happened::Rejoined { role }, t.restarts())
                    == Decision::Resume;""","""                    .decide(&Happened::Rejoined { role }, t.restarts())
                    != Decision::Resume;""")),
 ("hung: no kill", lambda s: nth(s,"if let Decision::Kill(_) =","if let Decision::Resume =")),
 ("exit past budget: no stop", lambda s: nth(s,"""w.note(format!("{why}: orderly stop of the rest"));
                self.stop(t, w, now)?;""","""w.note(format!("{why}: orderly stop of the rest"));""")),
 ("failed restart: no stop", lambda s: nth(s,"self.carry_out_stop(&d, t, w, now)?;\n            }\n        }\n        Ok(())","\n            }\n        }\n        Ok(())")),
 ("remote incarnation ignored", lambda s: nth(s,"self.remote_incarnation(slot, &st, t, w);","let _ = (&st, &w);")),
]
results=[]
try:
    for name,f in muts:
        open(F,'w').write(f(orig))
        r=subprocess.run(["cargo","test","--release","-p","executive","--lib","process_loop"],capture_output=True,text=True)
        out=r.stdout+r.stderr
        if "error[" in out or "could not compile" in out:
            verdict="did not compile"
        elif r.returncode!=0:
            failed=[l.split()[1] for l in out.splitlines() if l.startswith("test ") and l.endswith("FAILED")]
            verdict="caught by "+", ".join(failed)
        else:
            verdict="MISSED"
        results.append((name,verdict)); print(name, "->", verdict, flush=True)
finally:
    open(F,'w').write(orig)
if any(v != "did not compile" and not v.startswith("caught") for _, v in results):
    sys.exit(1)
