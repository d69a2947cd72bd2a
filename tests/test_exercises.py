"""The exercises: every reference solution passes its check, every blank says "not done yet",
every plausible wrong answer (a mutant) is rejected with a message naming the case, the quantity
(with its unit), expected against got, and a hint that points at the idea without giving the
solution's formula; the notebooks hold the exercises as ``exercises.cells`` writes them, the
solved ones label each folded solution "Show solution"; a newcomer's wrong then right answer in a
real kernel gives a failure, then a pass; and the commands say each status once (the
grader's own tests are in tests/test_grader.py)."""

from __future__ import annotations

import ast
import copy
import json
import re
from pathlib import Path

import numpy as np
import pytest

from bimode_edu.exercises import (
    EXERCISES,
    check,
    closed_loop,
    control,
    features,
    learning,
    loops,
)
from bimode_edu.exercises.cells import CELLS
from bimode_edu.exercises.notebooks import (
    SOLUTION_PROMPTS,
    exercise_cells,
    exercise_source,
    prompt_markdown,
    solve_notebook,
    write_versions,
)
from bimode_edu.task.metrics import Line

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))


def _solution(eid: str):
    """The reference solution's function (implement) or answer (predict, explore)."""
    ns = {"np": np}
    exec(CELLS[eid].solution, ns)
    defined = [v for k, v in ns.items() if k not in ("np", "__builtins__")]
    return defined[-1]


IMPLEMENT = [e for e, x in EXERCISES.items() if x.kind == "implement"]


def test_at_least_twenty_exercises_in_every_notebook_and_of_every_kind():
    assert len(EXERCISES) >= 20 and set(EXERCISES) == set(CELLS)
    per_notebook = {eid.split(".")[0] for eid in EXERCISES}
    assert per_notebook == {str(n) for n in range(1, 9)}
    assert {x.kind for x in EXERCISES.values()} == {
        "implement",
        "predict",
        "explore",
        "closed-loop",
    }


@pytest.mark.parametrize("eid", IMPLEMENT)
def test_every_reference_solution_passes_and_every_blank_is_not_done(eid):
    assert check(eid, _solution(eid)).passed, check(eid, _solution(eid))

    def blank(*args, **kwargs):
        raise NotImplementedError

    result = check(eid, blank)
    assert result.status == "not done" and "not done yet" in str(result)


def _m(source: str):
    ns = {"np": np}
    exec(source, ns)
    return next(v for k, v in ns.items() if callable(v) and k != "np")


#: Plausible wrong answers, each a mistake a student would make (units, signs, axes, the edges of
#: its inputs: where a trace starts, what is missing or odd in the data, the ends of every range,
#: even and odd counts, off by one): every one must be rejected, with a message. Each is separated
#: from the right answer by at least one fixed case (the drawn cases come on top).
MUTANTS = {
    "1.1": [
        (
            "velocity sign",
            "def f(lp, th, g, dt):\n a=1/(1+g*dt); lp=a*lp+(1-a)*th\n return lp, g*(lp-th)",
        ),
        ("forward Euler", "def f(lp, th, g, dt):\n lp=lp+g*dt*(th-lp)\n return lp, g*(th-lp)"),
        (
            "velocity from the old state",
            "def f(lp, th, g, dt):\n a=1/(1+g*dt)\n return a*lp+(1-a)*th, g*(th-lp)",
        ),
        (
            "a and 1 - a swapped",
            "def f(lp, th, g, dt):\n a=1/(1+g*dt); lp=(1-a)*lp+a*th\n return lp, g*(th-lp)",
        ),
        (
            "dt fixed at 1 ms",
            "def f(lp, th, g, dt):\n a=1/(1+g*0.001); lp=a*lp+(1-a)*th\n return lp, g*(th-lp)",
        ),
        (
            "exact exponential pole",
            "def f(lp, th, g, dt):\n a=np.exp(-g*dt); lp=a*lp+(1-a)*th\n return lp, g*(th-lp)",
        ),
        (
            "velocity without g (rad, not rad/s)",
            "def f(lp, th, g, dt):\n a=1/(1+g*dt); lp=a*lp+(1-a)*th\n return lp, th-lp",
        ),
        (
            "the old state returned",
            "def f(lp, th, g, dt):\n a=1/(1+g*dt); new=a*lp+(1-a)*th\n return lp, g*(th-new)",
        ),
        (
            "values swapped",
            "def f(lp, th, g, dt):\n a=1/(1+g*dt); lp=a*lp+(1-a)*th\n return g*(th-lp), lp",
        ),
        (
            "scalars only (float())",
            "def f(lp, th, g, dt):\n a=1/(1+g*dt); lp=a*float(lp)+(1-a)*float(th)\n return lp, g*(float(th)-lp)",
        ),
        (
            "the numbers as text",
            "def f(lp, th, g, dt):\n a=1/(1+g*dt); lp=a*lp+(1-a)*th\n return str(lp), str(g*(th-lp))",
        ),
    ],
    "1.2": [
        (
            "observer sign",
            "def f(lp,u,v,jn,g,dt):\n a=1/(1+g*dt); m=jn*g*v\n lp=a*lp+(1-a)*(u+m)\n return lp, lp+m",
        ),
        ("no momentum", "def f(lp,u,v,jn,g,dt):\n a=1/(1+g*dt)\n lp=a*lp+(1-a)*u\n return lp, lp"),
        (
            "momentum without g",
            "def f(lp,u,v,jn,g,dt):\n a=1/(1+g*dt); m=jn*v\n lp=a*lp+(1-a)*(u+m)\n return lp, lp-m",
        ),
        (
            "u filtered alone",
            "def f(lp,u,v,jn,g,dt):\n a=1/(1+g*dt); m=jn*g*v\n lp=a*lp+(1-a)*u\n return lp, lp-m",
        ),
        (
            "forward Euler",
            "def f(lp,u,v,jn,g,dt):\n m=jn*g*v\n lp=lp+g*dt*(u+m-lp)\n return lp, lp-m",
        ),
        (
            "dt fixed at 1 ms",
            "def f(lp,u,v,jn,g,dt):\n a=1/(1+g*0.001); m=jn*g*v\n lp=a*lp+(1-a)*(u+m)\n return lp, lp-m",
        ),
        (
            "the estimate as the state",
            "def f(lp,u,v,jn,g,dt):\n a=1/(1+g*dt); m=jn*g*v\n lp=a*lp+(1-a)*(u+m)\n return lp-m, lp-m",
        ),
        (
            "the old state's estimate",
            "def f(lp,u,v,jn,g,dt):\n a=1/(1+g*dt); m=jn*g*v\n new=a*lp+(1-a)*(u+m)\n return new, lp-m",
        ),
        (
            "momentum with g squared",
            "def f(lp,u,v,jn,g,dt):\n a=1/(1+g*dt); m=jn*g*g*v\n lp=a*lp+(1-a)*(u+m)\n return lp, lp-m",
        ),
    ],
    "1.3": [
        (
            "force sign",
            "def f(kp,kd,kf,tl,tf,vl,vf,ul,uf,d):\n return kp*(tl-tf)+kd*(vl-vf)+kf*(ul+uf)+d",
        ),
        (
            "pushed away",
            "def f(kp,kd,kf,tl,tf,vl,vf,ul,uf,d):\n return kp*(tf-tl)+kd*(vf-vl)-kf*(ul+uf)+d",
        ),
        (
            "force on the difference",
            "def f(kp,kd,kf,tl,tf,vl,vf,ul,uf,d):\n return kp*(tl-tf)+kd*(vl-vf)-kf*(ul-uf)+d",
        ),
        (
            "DOB subtracted",
            "def f(kp,kd,kf,tl,tf,vl,vf,ul,uf,d):\n return kp*(tl-tf)+kd*(vl-vf)-kf*(ul+uf)-d",
        ),
        (
            "gains swapped",
            "def f(kp,kd,kf,tl,tf,vl,vf,ul,uf,d):\n return kd*(tl-tf)+kp*(vl-vf)-kf*(ul+uf)+d",
        ),
        (
            "no DOB",
            "def f(kp,kd,kf,tl,tf,vl,vf,ul,uf,d):\n return kp*(tl-tf)+kd*(vl-vf)-kf*(ul+uf)",
        ),
        (
            "the follower's torque alone",
            "def f(kp,kd,kf,tl,tf,vl,vf,ul,uf,d):\n return kp*(tl-tf)+kd*(vl-vf)-kf*uf+d",
        ),
        (
            "force gain halved again",
            "def f(kp,kd,kf,tl,tf,vl,vf,ul,uf,d):\n return kp*(tl-tf)+kd*(vl-vf)-kf/2*(ul+uf)+d",
        ),
        (
            "velocity channel pushed away",
            "def f(kp,kd,kf,tl,tf,vl,vf,ul,uf,d):\n return kp*(tl-tf)+kd*(vf-vl)-kf*(ul+uf)+d",
        ),
    ],
    "2.1": [
        (
            "no hysteresis",
            "def f(t, x):\n mid=(x.max()+x.min())/2\n s=np.sign(x-mid)\n return int(np.sum(np.diff(s)<0))",
        ),
        (
            "no minimum swing",
            "def f(t, x):\n mid=(x.max()+x.min())/2\n h=0.25*(x.max()-x.min())/2\n side,n=-1,0\n for v in x:\n  if side<0 and v>mid+h: side=1\n  elif side>0 and v<mid-h: side=-1; n+=1\n return n",
        ),
        (
            "midline fixed at 0",
            "def f(t, x):\n lo,hi=np.percentile(x,[1,99])\n if (hi-lo)/2<0.05: return 0\n h=0.25*(hi-lo)/2\n side,n=-1,0\n for v in x:\n  if side<0 and v>h: side=1\n  elif side>0 and v<-h: side=-1; n+=1\n return n",
        ),
        (
            "always starts at the lower end",
            "def f(t, x):\n lo,hi=np.percentile(x,[1,99])\n if (hi-lo)/2<0.05: return 0\n mid,h=(hi+lo)/2,0.25*(hi-lo)/2\n side,n=-1,0\n for v in x:\n  if side<0 and v>mid+h: side=1\n  elif side>0 and v<mid-h: side=-1; n+=1\n return n",
        ),
        (
            "outgoing passes counted",
            "def f(t, x):\n lo,hi=np.percentile(x,[1,99])\n if (hi-lo)/2<0.05: return 0\n mid,h=(hi+lo)/2,0.25*(hi-lo)/2\n x=x if x[0]<=mid else 2*mid-x\n side,n=-1,0\n for v in x:\n  if side<0 and v>mid+h: side=1; n+=1\n  elif side>0 and v<mid-h: side=-1\n return n",
        ),
        (
            "a stroke as one pass",
            "def f(t, x):\n lo,hi=np.percentile(x,[1,99])\n if (hi-lo)/2<0.05: return 0\n mid,h=(hi+lo)/2,0.25*(hi-lo)/2\n x=x if x[0]<=mid else 2*mid-x\n side,n=-1,0\n for v in x:\n  if side<0 and v>mid+h: side=1; n+=1\n  elif side>0 and v<mid-h: side=-1; n+=1\n return n",
        ),
        (
            "min and max for the ends",
            "def f(t, x):\n lo,hi=x.min(),x.max()\n if (hi-lo)/2<0.05: return 0\n mid,h=(hi+lo)/2,0.25*(hi-lo)/2\n x=x if x[0]<=mid else 2*mid-x\n side,n=-1,0\n for v in x:\n  if side<0 and v>mid+h: side=1\n  elif side>0 and v<mid-h: side=-1; n+=1\n return n",
        ),
        (
            "band a quarter of the full range",
            "def f(t, x):\n lo,hi=np.percentile(x,[1,99])\n if (hi-lo)/2<0.05: return 0\n mid,h=(hi+lo)/2,0.25*(hi-lo)\n x=x if x[0]<=mid else 2*mid-x\n side,n=-1,0\n for v in x:\n  if side<0 and v>mid+h: side=1\n  elif side>0 and v<mid-h: side=-1; n+=1\n return n",
        ),
        (
            "minimum swing on the full range",
            "def f(t, x):\n lo,hi=np.percentile(x,[1,99])\n if hi-lo<0.05: return 0\n mid,h=(hi+lo)/2,0.25*(hi-lo)/2\n x=x if x[0]<=mid else 2*mid-x\n side,n=-1,0\n for v in x:\n  if side<0 and v>mid+h: side=1\n  elif side>0 and v<mid-h: side=-1; n+=1\n return n",
        ),
        (
            "the first return not counted",
            "def f(t, x):\n lo,hi=np.percentile(x,[1,99])\n if (hi-lo)/2<0.05: return 0\n mid,h=(hi+lo)/2,0.25*(hi-lo)/2\n x=x if x[0]<=mid else 2*mid-x\n side,n=-1,0\n for v in x:\n  if side<0 and v>mid+h: side=1\n  elif side>0 and v<mid-h: side=-1; n+=1\n return max(n-1,0)",
        ),
        (
            "the count as text",
            "def f(t, x):\n lo,hi=np.percentile(x,[1,99])\n if (hi-lo)/2<0.05: return '0'\n mid,h=(hi+lo)/2,0.25*(hi-lo)/2\n x=x if x[0]<=mid else 2*mid-x\n side,n=-1,0\n for v in x:\n  if side<0 and v>mid+h: side=1\n  elif side>0 and v<mid-h: side=-1; n+=1\n return str(n)",
        ),
        (
            "the solution committed before (min/max, starts below)",
            'def f(time, joint1):\n    lo, hi = np.min(joint1), np.max(joint1)\n    if (hi - lo) / 2 < 0.05:\n        return 0\n    mid, h = (hi + lo) / 2, 0.25 * (hi - lo) / 2\n    side, passes = -1, []\n    for x in joint1:\n        if side < 0 and x > mid + h:\n            side = 1\n            passes.append("out")\n        elif side > 0 and x < mid - h:\n            side = -1\n            passes.append("back")\n    return sum(1 for i in range(1, len(passes)) if passes[i] == "back")',
        ),
    ],
    "3.1": [
        (
            "mean, not median",
            "def f(t, p, b):\n return float(np.mean([p[(t>=s)&(t<e)].mean(axis=0) for s,e in zip(b[:-1],b[1:])]))",
        ),
        (
            "median over joints",
            "def f(t, p, b):\n return float(np.mean([np.median(p[(t>=s)&(t<e)].mean(axis=1)) for s,e in zip(b[:-1],b[1:])]))",
        ),
        (
            "abs(torque)",
            "def f(t, p, b):\n p=np.abs(p)\n return float(np.mean([np.median(p[(t>=s)&(t<e)],axis=0) for s,e in zip(b[:-1],b[1:])]))",
        ),
        (
            "end included",
            "def f(t, p, b):\n return float(np.mean([np.median(p[(t>=s)&(t<=e)],axis=0) for s,e in zip(b[:-1],b[1:])]))",
        ),
        (
            "start excluded",
            "def f(t, p, b):\n return float(np.mean([np.median(p[(t>s)&(t<e)],axis=0) for s,e in zip(b[:-1],b[1:])]))",
        ),
        (
            "one median over every stroke's samples",
            "def f(t, p, b):\n return float(np.mean(np.median(p[(t>=b[0])&(t<b[-1])],axis=0)))",
        ),
        (
            "the whole trace's median",
            "def f(t, p, b):\n return float(np.mean(np.median(p,axis=0)))",
        ),
        (
            "boundaries as samples at 100 Hz",
            "def f(t, p, b):\n return float(np.mean([np.median(p[int(round(s*100)):int(round(e*100))],axis=0) for s,e in zip(b[:-1],b[1:])]))",
        ),
        (
            "the last stroke dropped",
            "def f(t, p, b):\n return float(np.mean([np.median(p[(t>=b[k])&(t<b[k+1])],axis=0) for k in range(len(b)-2)]))",
        ),
        (
            "the lower middle value (torch's median)",
            "def f(t, p, b):\n m=[]\n for s,e in zip(b[:-1],b[1:]):\n  q=np.sort(p[(t>=s)&(t<e)],axis=0); m.append(q[(len(q)-1)//2])\n return float(np.mean(m))",
        ),
        (
            "Joint2 only",
            "def f(t, p, b):\n return float(np.mean([np.median(p[(t>=s)&(t<e),0]) for s,e in zip(b[:-1],b[1:])]))",
        ),
    ],
    "3.2": [
        (
            "line through every trial",
            "def f(x, y):\n x,y=np.asarray(x,float),np.asarray(y,float)\n a,b=np.polyfit(x,y,1)\n return a,b,y.max()-y.min()",
        ),
        (
            "R as std",
            "def f(x, y):\n x,y=np.asarray(x,float),np.asarray(y,float)\n u=np.unique(x); m=[y[x==v].mean() for v in u]\n a,b=np.polyfit(u,m,1)\n return a,b,y.std()",
        ),
        (
            "R of the group means",
            "def f(x, y):\n x,y=np.asarray(x,float),np.asarray(y,float)\n u=np.unique(x); m=np.array([y[x==v].mean() for v in u])\n a,b=np.polyfit(u,m,1)\n return a,b,m.max()-m.min()",
        ),
        (
            "intercept as level 0's mean",
            "def f(x, y):\n x,y=np.asarray(x,float),np.asarray(y,float)\n u=np.unique(x); m=np.array([y[x==v].mean() for v in u])\n a,b=np.polyfit(u,m,1)\n return a,m[0],y.max()-y.min()",
        ),
        (
            "slope from the two end levels",
            "def f(x, y):\n x,y=np.asarray(x,float),np.asarray(y,float)\n u=np.unique(x); m=np.array([y[x==v].mean() for v in u])\n a=(m[-1]-m[0])/(u[-1]-u[0])\n return a,np.mean(m)-a*np.mean(u),y.max()-y.min()",
        ),
        (
            "trials assumed in equal blocks",
            "def f(x, y):\n x,y=np.asarray(x,float),np.asarray(y,float)\n m=y.reshape(3,-1).mean(axis=1)\n a,b=np.polyfit([0,0.5,1],m,1)\n return a,b,y.max()-y.min()",
        ),
        (
            "levels fixed at 0, 0.5, 1",
            "def f(x, y):\n x,y=np.asarray(x,float),np.asarray(y,float)\n u=np.array([0,0.5,1]); m=np.array([y[x==v].mean() if (x==v).any() else np.nan for v in u])\n a,b=np.polyfit(u,m,1)\n return a,b,y.max()-y.min()",
        ),
        (
            "a and b swapped",
            "def f(x, y):\n x,y=np.asarray(x,float),np.asarray(y,float)\n u=np.unique(x); m=[y[x==v].mean() for v in u]\n a,b=np.polyfit(u,m,1)\n return b,a,y.max()-y.min()",
        ),
        (
            "R as the half-range",
            "def f(x, y):\n x,y=np.asarray(x,float),np.asarray(y,float)\n u=np.unique(x); m=[y[x==v].mean() for v in u]\n a,b=np.polyfit(u,m,1)\n return a,b,(y.max()-y.min())/2",
        ),
    ],
    "3.3": [
        ("no square root", "def f(a,b,c,d,R):\n return ((a-c)/R)**2+((b-d)/R)**2"),
        ("original normaliser", "def f(a,b,c,d,R):\n return np.sqrt(((a-c)/a)**2+((b-d)/b)**2)"),
        ("terms added, not squared (L1)", "def f(a,b,c,d,R):\n return abs(a-c)/R+abs(b-d)/R"),
        ("divided by R squared", "def f(a,b,c,d,R):\n return np.sqrt((a-c)**2+(b-d)**2)/R**2"),
        (
            "only the slope divided by R",
            "def f(a,b,c,d,R):\n return np.sqrt(((a-c)/R)**2+(b-d)**2)",
        ),
        (
            "the mean of the squares",
            "def f(a,b,c,d,R):\n return np.sqrt((((a-c)/R)**2+((b-d)/R)**2)/2)",
        ),
        ("signed sum", "def f(a,b,c,d,R):\n return ((a-c)+(b-d))/R"),
        ("the square root of R", "def f(a,b,c,d,R):\n return np.sqrt(((a-c)**2+(b-d)**2)/R)"),
    ],
    "4.1": [
        ("scale, not 1 + scale", "def f(x, s, c):\n return x*c[:,None]+s[:,None]"),
        ("no token axis", "def f(x, s, c):\n return x*(1+c)+s"),
        ("the token axis in front", "def f(x, s, c):\n return x*(1+c[None])+s[None]"),
        ("the shift scaled too", "def f(x, s, c):\n return (x+s[:,None])*(1+c[:,None])"),
        ("minus the shift", "def f(x, s, c):\n return x*(1+c[:,None])-s[:,None]"),
        (
            "normalised again",
            "def f(x, s, c):\n import torch\n x=torch.nn.functional.layer_norm(x,x.shape[-1:])\n return x*(1+c[:,None])+s[:,None]",
        ),
        ("1 - scale", "def f(x, s, c):\n return x*(1-c[:,None])+s[:,None]"),
    ],
    "4.3": [
        ("DiT's alpha gate", "def f(h, b, a):\n return h+a[:,None]*b"),
        ("no token axis", "def f(h, b, a):\n return h+(1+a)*b"),
        ("the gate on the stream", "def f(h, b, a):\n return (1+a[:,None])*h+b"),
        ("the gate on both", "def f(h, b, a):\n return (1+a[:,None])*(h+b)"),
        ("1 - alpha", "def f(h, b, a):\n return h+(1-a[:,None])*b"),
        ("the stream forgotten", "def f(h, b, a):\n return (1+a[:,None])*b"),
    ],
    "5.1": [
        (
            "mean, not median",
            "def f(z, y):\n z,y=np.asarray(z,float),np.asarray(y,float)\n return np.array([[z[y[:,s]==v,s].mean() for v in (0,0.5,1)] for s in range(2)])",
        ),
        (
            "the other axis's labels",
            "def f(z, y):\n z,y=np.asarray(z,float),np.asarray(y,float)\n return np.array([[np.median(z[y[:,1-s]==v,s]) for v in (0,0.5,1)] for s in range(2)])",
        ),
        (
            "np.median (the mean of the two middle values)",
            "def f(z, y):\n z,y=np.asarray(z,float),np.asarray(y,float)\n return np.array([[np.median(z[y[:,s]==v,s]) if (y[:,s]==v).any() else np.nan for v in (0,0.5,1)] for s in range(2)])",
        ),
        (
            "0 for a missing level",
            "def f(z, y):\n z,y=np.asarray(z,float),np.asarray(y,float)\n out=np.zeros((2,3))\n for s in range(2):\n  for j,v in enumerate((0,0.5,1)):\n   c=np.sort(z[y[:,s]==v,s])\n   if len(c): out[s,j]=c[(len(c)-1)//2]\n return out",
        ),
        (
            "transposed (levels by axes)",
            "def f(z, y):\n z,y=np.asarray(z,float),np.asarray(y,float)\n out=np.full((3,2),np.nan)\n for s in range(2):\n  for j,v in enumerate((0,0.5,1)):\n   c=np.sort(z[y[:,s]==v,s])\n   if len(c): out[j,s]=c[(len(c)-1)//2]\n return out",
        ),
        (
            "a median over both axes' z",
            "def f(z, y):\n z,y=np.asarray(z,float),np.asarray(y,float)\n out=np.full((2,3),np.nan)\n for s in range(2):\n  for j,v in enumerate((0,0.5,1)):\n   c=np.sort(z[y[:,s]==v].ravel())\n   if len(c): out[s,j]=c[(len(c)-1)//2]\n return out",
        ),
        (
            "the upper middle value",
            "def f(z, y):\n z,y=np.asarray(z,float),np.asarray(y,float)\n out=np.full((2,3),np.nan)\n for s in range(2):\n  for j,v in enumerate((0,0.5,1)):\n   c=np.sort(z[y[:,s]==v,s])\n   if len(c): out[s,j]=c[len(c)//2]\n return out",
        ),
        (
            "a level's samples on both axes",
            "def f(z, y):\n z,y=np.asarray(z,float),np.asarray(y,float)\n out=np.full((2,3),np.nan)\n for s in range(2):\n  for j,v in enumerate((0,0.5,1)):\n   c=np.sort(z[(y==v).all(axis=1),s])\n   if len(c): out[s,j]=c[(len(c)-1)//2]\n return out",
        ),
        (
            "the solution committed before (np.median)",
            "def f(z, labels):\n    z, labels = np.asarray(z, float), np.asarray(labels, float)\n    out = np.full((z.shape[1], 3), np.nan)\n    for s in range(z.shape[1]):\n        for j, level in enumerate((0.0, 0.5, 1.0)):\n            chosen = np.abs(labels[:, s] - level) < 1e-6\n            if chosen.any():\n                out[s, j] = np.median(z[chosen, s])\n    return out",
        ),
    ],
    "5.2": [
        (
            "off by one",
            "def f(L, t, k):\n a=t+np.arange(k)\n return L[np.minimum(a,len(L)-1)], a>=len(L)",
        ),
        (
            "a slice: short near the end",
            "def f(L, t, k):\n return L[t+1:t+1+k], np.arange(k)+t+1>=len(L)",
        ),
        (
            "padding from > not >=",
            "def f(L, t, k):\n a=t+1+np.arange(k)\n return L[np.minimum(a,len(L)-1)], a>len(L)",
        ),
        (
            "the mask inverted",
            "def f(L, t, k):\n a=t+1+np.arange(k)\n return L[np.minimum(a,len(L)-1)], a<len(L)",
        ),
        (
            "k fixed at 5",
            "def f(L, t, k):\n a=t+1+np.arange(5)\n return L[np.minimum(a,len(L)-1)], a>=len(L)",
        ),
        (
            "the past k states",
            "def f(L, t, k):\n a=t-k+1+np.arange(k)\n return L[np.maximum(a,0)], a<0",
        ),
        (
            "the mask one row early",
            "def f(L, t, k):\n a=t+1+np.arange(k)\n return L[np.minimum(a,len(L)-1)], a>=len(L)-1",
        ),
        (
            "the number of padded rows",
            "def f(L, t, k):\n a=t+1+np.arange(k)\n return L[np.minimum(a,len(L)-1)], int((a>=len(L)).sum())",
        ),
    ],
    "6.1": [
        (
            "newest weighed most",
            "def f(p, m):\n w=np.exp(-m*np.arange(len(p)))[::-1]\n return (w[:,None]*p).sum(0)/w.sum()",
        ),
        (
            "weights not normalised",
            "def f(p, m):\n w=np.exp(-m*np.arange(len(p)))\n return (w[:,None]*p).sum(0)",
        ),
        (
            "exp(+m i)",
            "def f(p, m):\n w=np.exp(m*np.arange(len(p)))\n return (w[:,None]*p).sum(0)/w.sum()",
        ),
        ("m ignored: the plain mean", "def f(p, m):\n return np.asarray(p).mean(axis=0)"),
        (
            "the wrong axis",
            "def f(p, m):\n w=np.exp(-m*np.arange(np.shape(p)[1]))\n return (w[None,:]*p).sum(1)/w.sum()",
        ),
        ("the oldest prediction only", "def f(p, m):\n return np.asarray(p)[0]"),
        ("the newest prediction only", "def f(p, m):\n return np.asarray(p)[-1]"),
    ],
    "6.2": [
        (
            "nearest level",
            "def f(c, y):\n return float(c[int(np.argmin(np.abs(np.array([0,0.5,1])-y)))])",
        ),
        ("a straight line from level 0 to 1", "def f(c, y):\n return float(c[0]+y*(c[2]-c[0]))"),
        (
            "segment by int(2 y)",
            "def f(c, y):\n i=int(2*y); u=(y-0.5*i)/0.5\n return float(c[i]+u*(c[i+1]-c[i]))",
        ),
        (
            "the fraction not rescaled",
            "def f(c, y):\n i=min(int(2*y),1); u=y-0.5*i\n return float(c[i]+u*(c[i+1]-c[i]))",
        ),
        ("y mirrored", "def f(c, y):\n return float(np.interp(1-y,[0,0.5,1],c))"),
        ("np.interp's arguments swapped", "def f(c, y):\n return float(np.interp(y,c,[0,0.5,1]))"),
        ("the lower level's command", "def f(c, y):\n return float(c[min(int(2*y),2)])"),
        ("an array, not a number", "def f(c, y):\n return np.interp([y],[0,0.5,1],c)"),
    ],
    "7.2": [
        (
            "factors swapped",
            "def f(v, fac):\n has={'use_zu':{'decoder-conditioned','bimode'},'decoder_conditioning':{'baseline','decoder-conditioned'}}[fac]\n return float(np.mean([x for k,x in v.items() if k in has])-np.mean([x for k,x in v.items() if k not in has]))",
        ),
        (
            "the sign reversed",
            "def f(v, fac):\n has={'decoder_conditioning':{'decoder-conditioned','bimode'},'use_zu':{'baseline','decoder-conditioned'}}[fac]\n return float(np.mean([x for k,x in v.items() if k not in has])-np.mean([x for k,x in v.items() if k in has]))",
        ),
        (
            "sums, not means",
            "def f(v, fac):\n has={'decoder_conditioning':{'decoder-conditioned','bimode'},'use_zu':{'baseline','decoder-conditioned'}}[fac]\n return float(np.sum([x for k,x in v.items() if k in has])-np.sum([x for k,x in v.items() if k not in has]))",
        ),
        (
            "the dict's order assumed",
            "def f(v, fac):\n b,n,d,m=list(v.values())\n return (d+m)/2-(b+n)/2 if fac=='decoder_conditioning' else (b+d)/2-(n+m)/2",
        ),
        (
            "one pair only (a simple effect)",
            "def f(v, fac):\n return v['bimode']-v['no-zu'] if fac=='decoder_conditioning' else v['baseline']-v['no-zu']",
        ),
        (
            "the interaction",
            "def f(v, fac):\n return (v['bimode']-v['no-zu'])-(v['decoder-conditioned']-v['baseline'])",
        ),
        (
            "a ratio, not a difference",
            "def f(v, fac):\n has={'decoder_conditioning':{'decoder-conditioned','bimode'},'use_zu':{'baseline','decoder-conditioned'}}[fac]\n return float(np.mean([x for k,x in v.items() if k in has])/np.mean([x for k,x in v.items() if k not in has]))",
        ),
    ],
    "8.1": [
        ("relative to the policy", "def f(a,b,c,d):\n return abs(a-c)/abs(c), abs(b-d)/abs(d)"),
        ("no absolute value", "def f(a,b,c,d):\n return (a-c)/a, (b-d)/b"),
        ("abs on the numerator only", "def f(a,b,c,d):\n return abs(a-c)/a, abs(b-d)/b"),
        ("the terms squared", "def f(a,b,c,d):\n return ((a-c)/a)**2, ((b-d)/b)**2"),
        ("the terms swapped", "def f(a,b,c,d):\n return abs(b-d)/abs(b), abs(a-c)/abs(a)"),
        ("in per cent", "def f(a,b,c,d):\n return 100*abs(a-c)/abs(a), 100*abs(b-d)/abs(b)"),
        (
            "the combined MDE, not its terms",
            "def f(a,b,c,d):\n return float(np.sqrt(((a-c)/a)**2+((b-d)/b)**2))",
        ),
    ],
}


def test_every_implement_exercise_keeps_a_mutant():
    assert set(MUTANTS) == set(IMPLEMENT)


@pytest.mark.parametrize(
    ("eid", "name", "source"), [(e, n, s) for e, ms in MUTANTS.items() for n, s in ms]
)
def test_every_mutant_is_rejected_with_the_case_expected_got_and_a_hint(eid, name, source):
    result = check(eid, _m(source))
    assert result.status == "fail", f"{eid}: the mutant '{name}' passed"
    text = str(result)
    assert text.startswith(f"✗ Exercise {eid}") and "Hint:" in text, text
    assert ("expected" in text and "got" in text) or "raised" in text, text
    assert "Traceback" not in text


def _value_failures(eid):
    """The messages of the mutants of ``eid`` that return a wrong value (not those that raise)."""
    texts = [str(check(eid, _m(source))) for _, source in MUTANTS[eid]]
    return [t for t in texts if "expected" in t and "raised" not in t]


@pytest.mark.parametrize("eid", IMPLEMENT)
def test_a_failing_case_names_the_quantity_and_its_unit_never_value_n(eid):
    returns = EXERCISES[eid].returns
    assert returns and all(name.strip() for name in returns), eid
    failures = _value_failures(eid)
    assert failures, f"{eid}: no mutant fails on a value"
    for text in failures:
        first = text.splitlines()[0]
        assert any(f", {name}" in first for name in returns), (returns, first)
        assert not re.search(r"\bvalue \d", first), first


def test_the_velocity_sign_mutant_names_the_velocity():
    text = str(check("1.1", _m(MUTANTS["1.1"][0][1])))
    assert "velocity (rad/s): expected 0.566, got -0.566" in text, text


def test_a_wrong_number_of_values_names_the_values_expected():
    text = str(check("1.1", lambda lp, theta, g, dt: theta))
    assert "2 values were expected (new low-pass state lp (rad), velocity (rad/s))" in text, text


# --- the hints: the idea to look at, never the formula (the folded solution is one click further)
def _flat(text: str) -> str:
    """A formula as text, spelled one way: no spaces or '*', '**' as '^', no 'np.', 1.0 as 1,
    abs(x) as |x|."""
    text = text.lower().replace("**", "^").replace("np.", "")
    text = re.sub(r"abs\(([^()]*)\)", r"|\1|", text)
    text = re.sub(r"\b(\d+)\.0\b", r"\1", text)
    return re.sub(r"[\s*]", "", text)


def _solution_formulas(source: str) -> set[str]:
    """Every formula of a solution's code (an operation, a call or an index, as a hint would spell
    it), of at least 7 characters: shorter ones ('a - c') may be named by a hint, and so may a
    lookup by name (reference['temporal']: where to look, not how to compute)."""
    kinds = (ast.BinOp, ast.Call, ast.Subscript, ast.Compare, ast.BoolOp)
    found = {
        _flat(ast.unparse(n))
        for n in ast.walk(ast.parse(source))
        if isinstance(n, kinds)
        and not (isinstance(n, ast.Subscript) and isinstance(n.slice, ast.Constant))
    }
    return {f for f in found if len(f) >= 7}


#: A formula written out: two arithmetic operators chained between operands ("(max + min) / 2").
_FORMULA = re.compile(r"[\w)\]|]\s*[-+*/^]\s*[\w(|\[]+[\w\s()\[\]|]*?[-+*/^]\s*[\w(|]")


def _giveaways(eid: str, hint: str) -> list[str]:
    words = re.sub(r"(?<=[a-z])-(?=[a-z])", "", hint.lower())  # "half-range" is no minus
    flat = _flat(hint)
    found = [f for f in _solution_formulas(CELLS[eid].solution) if f in flat]
    return found + _FORMULA.findall(words)


#: First hints that gave the formula away once: the test must still see them.
OLD_HINTS = {
    "1.1": "a = 1 / (1 + g dt); the new state is a lp + (1 - a) theta",
    "2.1": "take the midline (max + min) / 2 and count a crossing",
    "3.3": "sqrt(((a - c) / R)^2 + ((b - d) / R)^2): both differences divided by the same R",
    "4.1": "give them a token axis (shift[:, None]) and scale by 1 + scale",
    "4.3": "h + (1 + alpha) branch, alpha broadcast over the tokens",
    "5.1": "the samples whose label on THAT axis (labels[:, s]) is v",
    "7.2": "decoder conditioning: (decoder-conditioned + bimode) / 2 - (baseline + no-zu) / 2",
    "8.1": "|a - c| / |a| and |b - d| / |b|: relative to the REFERENCE line",
}


@pytest.mark.parametrize("eid", sorted(EXERCISES))
def test_no_first_hint_gives_the_solution_away(eid):
    hint = EXERCISES[eid].hint
    assert not _giveaways(eid, hint), (eid, _giveaways(eid, hint), hint)
    assert 20 <= len(hint) <= 260, (eid, len(hint))  # short and pointed
    assert CELLS[eid].solution not in hint


@pytest.mark.parametrize("eid", sorted(OLD_HINTS))
def test_the_giveaway_test_sees_a_formula_in_a_hint(eid):
    assert _giveaways(eid, OLD_HINTS[eid]), eid


def test_an_answer_that_raises_is_a_failure_naming_the_case_not_a_traceback():
    def broken(lp, theta, g, dt):
        return lp / 0 + theta["x"]

    result = check("1.1", broken)
    assert result.status == "fail" and "your function raised ZeroDivisionError" in str(result)
    assert "on a first step from rest" in str(result)


# --- checks that catch real mistakes (issue 44) -----------------------------------------------------
#: Each implement exercise's fixed cases (the drawn ones come on top).
FIXED_CASES = {
    "1.1": control.VELOCITY_CASES,
    "1.2": control.OBSERVER_CASES,
    "1.3": control.FOLLOWER_CASES,
    "2.1": control.STROKE_CASES,
    "3.1": features.PHYSICAL_CASES,
    "3.2": features.LINE_CASES,
    "3.3": features.MDE_CASES,
    "4.1": learning.MODULATE_CASES,
    "4.3": learning.RESIDUAL_CASES,
    "5.1": learning.COMMAND_CASES,
    "5.2": learning.CHUNK_CASES,
    "6.1": closed_loop.ENSEMBLE_CASES,
    "6.2": closed_loop.INTERPOLATE_CASES,
    "7.2": closed_loop.EFFECT_CASES,
    "8.1": closed_loop.ORIGINAL_CASES,
}


def _fingerprint(value) -> str:
    """Every number of a case's arguments, to the bit: what must never change."""
    import hashlib

    import torch

    h = hashlib.sha256()

    def walk(v):
        if isinstance(v, torch.Tensor):
            h.update(v.detach().numpy().tobytes())
        elif isinstance(v, np.ndarray):
            h.update(v.tobytes())
        elif isinstance(v, (tuple, list)):
            h.update(b"[")
            for x in v:
                walk(x)
        elif isinstance(v, dict):
            for k, x in v.items():
                h.update(repr(k).encode())
                walk(x)
        else:
            h.update(repr(v).encode())

    walk(value)
    return h.hexdigest()


def test_the_fixed_cases_are_those_of_each_check():
    assert set(FIXED_CASES) == set(IMPLEMENT)
    for eid, cases in FIXED_CASES.items():
        seen = []
        ref = EXERCISES[eid].reference
        check(eid, lambda *a, _s=seen, _r=ref: _s.append(a) or _r(*a))
        assert len(seen) > len(cases) and [_fingerprint(c.args) for c in cases] == [
            _fingerprint(a) for a in seen[: len(cases)]
        ], eid


@pytest.mark.parametrize("eid", IMPLEMENT)
def test_the_reference_solution_passes_whoever_the_student_is_and_fast(eid, monkeypatch):
    """Drawn cases for 30 students, each check under a second (the library's own function, which
    a student can import as EXERCISES[id].reference, passes too: it IS the right answer)."""
    import time

    for n in range(30):
        monkeypatch.setenv("BIMODE_EDU_STUDENT", f"student {n}")
        start = time.perf_counter()
        result = check(eid, _solution(eid))
        assert result.passed and time.perf_counter() - start < 1.0, (n, result)
    assert check(eid, EXERCISES[eid].reference).passed


def test_the_cases_drawn_depend_on_the_student_and_on_nothing_else(monkeypatch):
    from bimode_edu.exercises.checker import DEFAULT_STUDENT, drawn_cases

    def drawn(who):
        if who is None:
            monkeypatch.delenv("BIMODE_EDU_STUDENT", raising=False)
        else:
            monkeypatch.setenv("BIMODE_EDU_STUDENT", who)
        return [_fingerprint(c.args) for c in drawn_cases(control._velocity_draws, "1.1")]

    assert drawn("alice") == drawn("alice") != drawn("bob")
    assert drawn(None) == drawn("") == drawn(DEFAULT_STUDENT) != drawn("alice")
    assert all("drawn case" in c.what for c in drawn_cases(control._velocity_draws, "1.1"))


@pytest.mark.parametrize("eid", IMPLEMENT)
def test_an_answer_tuned_to_the_fixed_cases_fails_on_a_drawn_one(eid):
    ref = EXERCISES[eid].reference
    known = {_fingerprint(c.args): ref(*copy.deepcopy(c.args)) for c in FIXED_CASES[eid]}

    def tuned(*args):
        return known.get(_fingerprint(args))

    result = check(eid, tuned)
    assert result.status == "fail" and "on drawn case" in str(result), result
    assert "None (a missing return?)" in str(result), result


def _stringified(value):
    if isinstance(value, tuple):
        return tuple(_stringified(v) for v in value)
    if isinstance(value, np.ndarray) or hasattr(value, "numpy"):
        return np.asarray(value).astype(str)
    return str(value)


@pytest.mark.parametrize("eid", IMPLEMENT)
def test_the_right_numbers_as_text_fail(eid):
    result = check(eid, lambda *a: _stringified(EXERCISES[eid].reference(*a)))
    assert result.status == "fail" and "(text, not " in str(result), result
    assert "expected a number" in str(result) or "of numbers" in str(result), result


def test_a_number_as_text_says_what_came_and_what_was_expected():
    velocity = EXERCISES["1.1"].reference
    text = str(check("1.1", lambda *a: (velocity(*a)[0], "0.566")))
    assert "velocity (rad/s): expected a number, got a str '0.566' (text, not a number)" in text, (
        text
    )


@pytest.mark.parametrize(
    ("answer", "said"),
    [
        (lambda *a: None, "got None (a missing return?)"),
        (lambda *a: True, "expected a number, got a bool True"),
        (lambda *a: 1j, "of complex numbers"),
        (lambda *a: [0.5, "x"], "holding text"),
        (lambda *a: [0.5, [1.0, 2.0]], "not an array of numbers"),
        (0.566, "expected a function (a def), got a float 0.566"),
    ],
)
def test_a_value_of_the_wrong_type_is_named(answer, said):
    result = check("1.3", answer)
    assert result.status == "fail" and said in str(result), result


def _float32(value):
    """A value with its floats in float32 (numpy arrays and scalars, torch tensors)."""
    import torch

    if isinstance(value, tuple):
        return tuple(_float32(v) for v in value)
    if isinstance(value, list) and all(isinstance(v, float) for v in value):
        return [np.float32(v) for v in value]
    if isinstance(value, dict):
        return {k: _float32(v) for k, v in value.items()}
    if isinstance(value, torch.Tensor):
        return value.float()
    if isinstance(value, np.ndarray) and value.dtype.kind == "f":
        return value.astype(np.float32)
    if isinstance(value, (float, np.floating)):
        return np.float32(value)
    return value


@pytest.mark.parametrize("eid", IMPLEMENT)
def test_a_right_answer_in_float32_passes(eid, monkeypatch):
    """The reference's values rounded to float32, and the reference solution computed in float32
    from float32 inputs, for a few students' drawn cases."""
    solution, ref = _solution(eid), EXERCISES[eid].reference
    for n in range(5):
        monkeypatch.setenv("BIMODE_EDU_STUDENT", f"student {n}")
        rounded = check(eid, lambda *a: _float32(ref(*a)))
        computed = check(eid, lambda *a: _float32(solution(*_float32(a))))
        assert rounded.passed and computed.passed, (n, rounded, computed)


def test_the_reported_float32_answer_passes_and_a_close_miss_shows_the_difference():
    def in_float32(lp, theta, g, dt):
        a = np.float32(1) / (np.float32(1) + np.float32(g) * np.float32(dt))
        lp = a * np.float32(lp) + (np.float32(1) - a) * np.float32(theta)
        return lp, np.float32(g) * (np.float32(theta) - lp)

    assert check("1.1", in_float32).passed

    def float32_then_float(lp, theta, g, dt):  # float64 values off by float32's rounding
        lp, v = in_float32(lp, theta, g, dt)
        return float(lp) if np.ndim(lp) == 0 else lp.astype(float), v.astype(float)

    text = str(check("1.1", float32_then_float))
    assert "expected 0.000566" in text and "(differs by" in text and "float32" in text, text
    first = text.splitlines()[0]
    expected, got = re.search(r"expected ([\d.e-]+), got ([\d.e-]+)", first).groups()
    assert expected != got, first  # never "expected 0.000566, got 0.000566"


def _vandal(*args):
    """An answer that changes every argument it can, in place, then returns nonsense."""
    import torch

    for a in args:
        if isinstance(a, np.ndarray):
            a[...] = 7
        elif isinstance(a, torch.Tensor):
            a.fill_(7.0)
        elif isinstance(a, (list, dict)):
            a.clear()
    return 0.0


@pytest.mark.parametrize("eid", IMPLEMENT)
def test_an_answer_that_changes_its_arguments_leaves_the_cases_as_they_were(eid):
    before = [_fingerprint(c.args) for c in FIXED_CASES[eid]]
    assert check(eid, _vandal).status == "fail"
    assert [_fingerprint(c.args) for c in FIXED_CASES[eid]] == before
    assert check(eid, _solution(eid)).passed  # not a traceback until the kernel restarts
    arrays = [a for c in FIXED_CASES[eid] for a in c.args if isinstance(a, np.ndarray)]
    assert all(not a.flags.writeable for a in arrays)  # and no one else can change them


def _hangs(seconds):
    """An answer that takes ``seconds`` (and then returns: a test must not leave one spinning)."""
    import time

    def never_soon(lp, theta, g, dt):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            try:
                pass
            except Exception:  # what a student's guard would be: it must not swallow the limit
                pass
        return lp, theta

    return never_soon


def test_an_answer_that_never_returns_is_stopped_at_the_time_limit(monkeypatch):
    import signal
    import time

    monkeypatch.setenv("BIMODE_EDU_TIME_LIMIT", "0.5")
    before = signal.getsignal(signal.SIGALRM)
    start = time.monotonic()
    result = check("1.1", _hangs(20.0))
    assert time.monotonic() - start < 5.0  # stopped, in the main thread, not waited out
    assert result.status == "fail", result
    assert "on a first step from rest" in str(result) and "did not return within 0.5 s" in str(
        result
    )
    assert (
        signal.getsignal(signal.SIGALRM) is before and signal.getitimer(signal.ITIMER_REAL)[0] == 0
    )
    assert check("1.1", _solution("1.1")).passed  # nothing left behind
    monkeypatch.setenv("BIMODE_EDU_TIME_LIMIT", "0")  # no limit: the slow answer is waited for
    assert check("1.1", _hangs(0.01)).status == "fail"


def test_the_time_limit_keeps_a_timer_set_before_it():
    import signal

    fired = []
    previous = signal.signal(signal.SIGALRM, lambda *a: fired.append(1))
    try:
        signal.setitimer(signal.ITIMER_REAL, 30.0)
        assert check("1.1", _solution("1.1")).passed
        left = signal.getitimer(signal.ITIMER_REAL)[0]
        assert 25.0 < left <= 30.0 and not fired
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def test_off_the_main_thread_a_hang_is_reported_from_a_worker_thread(monkeypatch):
    import threading

    monkeypatch.setenv("BIMODE_EDU_TIME_LIMIT", "0.3")
    found = {}
    thread = threading.Thread(target=lambda: found.update(r=check("1.1", _hangs(3.0))))
    thread.start()
    thread.join(20)
    text = str(found["r"])
    assert "on a first step from rest" in text and "did not return within 0.3 s" in text, text
    assert "may still be running" in text and "restart the kernel" in text, text


@pytest.mark.parametrize(
    ("raise_it", "said"),
    [
        ("import sys; sys.exit()", "your function raised SystemExit (sys.exit() or exit()"),
        ("raise SystemExit(3)", "raised SystemExit: 3"),
        ("raise GeneratorExit('gone')", "raised GeneratorExit: gone"),
        ("raise BaseException('odd\\nand long')", "raised BaseException: odd and long"),
        ("raise ValueError('x' * 500)", "raised ValueError: xxx"),
    ],
)
def test_every_exception_is_one_line_naming_it_and_the_case(raise_it, said):
    result = check("1.1", _m(f"def f(lp, th, g, dt):\n {raise_it}"))
    text = str(result)
    assert result.status == "fail" and said in text, text
    assert text.splitlines()[0].startswith("✗ Exercise 1.1") and "on a first step from rest" in text
    assert len(text.splitlines()) == 2 and len(text.splitlines()[0]) < 400, text


def test_the_stop_button_still_stops_a_check():
    def interrupted(lp, theta, g, dt):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        check("1.1", interrupted)


@pytest.mark.parametrize(
    ("eid", "answer", "said"),
    [
        ("2.2", float("nan"), "NaN is not an answer: write the number you expect"),
        ("2.2", np.float64("nan"), "NaN is not an answer"),
        ("2.2", float("inf"), "inf is not an answer"),
        ("2.2", "5", "the answer is a str '5'; expected a number (seconds per stroke)"),
        ("2.2", True, "a bool; expected a number"),
        ("2.2", [5.0], "expected one number"),
        ("4.2", "zero", "expected a number"),
        ("6.3", float("nan"), "NaN is not an answer"),
        ("8.2", "four", "expected a number"),
        ("1.4", 0.5, "names no direction: write 'rises' or 'falls'"),
        ("1.4", "it depends", "names no direction"),
        ("7.1", 3, "is not a set of names"),
        ("8.3", "maybe", "neither yes nor no"),
    ],
)
def test_a_predict_or_explore_answer_of_the_wrong_kind_is_named(eid, answer, said):
    measured, name, _ = MEASURED[eid]
    result = check(eid, answer, **{name: measured})
    assert result.status == "fail" and said in str(result) and "Hint:" in str(result), result


def test_a_numpy_number_is_a_number():
    measured, name, _ = MEASURED["2.2"]
    assert check("2.2", np.float32(5.1), **{name: measured}).passed
    assert check("2.2", np.array(5.0), **{name: measured}).passed


# --- predict and explore: compared with what the notebook measured ----------------------------------
class _Episode:
    def __init__(self, y_temp: float, temporal: float) -> None:
        self.y_temp, self.features = y_temp, {"temporal": temporal}


def _response(press_at):
    directive = [0.0, 0.25, 0.5, 0.75, 1.0]
    return {
        "physical": {
            "curves": {"0.5": {"directive": directive, "mean": [press_at(y) for y in directive]}}
        }
    }


def _table(bimode: float, baseline: float) -> dict:
    def row(name, v):
        return {"configuration": name, "temporal": {"mde": {"mean": v}}}

    return {"rows": [row("bimode", bimode), row("baseline", baseline)]}


MEASURED = {
    "1.4": ({"cutoff_rad_s": [20, 150], "tracking_rms_rad": [0.004, 0.001]}, "sweep", "rises"),
    "2.2": (_Episode(0.25, 5.1), "episode", 3.0),
    "4.2": (0.0, "measured", 0.5),
    "6.3": (_response(lambda y: 0.05 + 0.7 * y), "response", 0.9),
    "7.1": (
        {
            "baseline": {"shift": 0.2},
            "no-zu": {"shift": 0.0},
            "decoder-conditioned": {"shift": 0.1},
            "bimode": {"shift": 0.0},
        },
        "mismatch",
        {"bimode"},
    ),
    "8.2": (
        {"temporal": Line(-4.0, 6.0, (0, 0.5, 1), (6, 4, 2), 4.6, (5, 5, 5))},
        "reference",
        4.0,
    ),
    "8.3": (_table(0.087, 0.134), "table", "no"),
}
#: Where a solution finds the measurement, when the notebook names it otherwise than the check.
NOTEBOOK_NAME = {"8.3": "record", "6.3": "responses"}


@pytest.mark.parametrize("eid", sorted(MEASURED))
def test_predict_and_explore_compare_with_the_measurement(eid):
    measured, name, wrong = MEASURED[eid]
    assert EXERCISES[eid].kind in ("predict", "explore")
    variable = NOTEBOOK_NAME.get(eid, name)
    ns = {"np": np, variable: [measured] if eid == "6.3" else measured}
    exec(CELLS[eid].solution, ns)
    answer = ns[CELLS[eid].stub.split("=")[0].strip()]
    assert check(eid, answer, **{name: measured}).passed, check(eid, answer, **{name: measured})
    wrong_result = check(eid, wrong, **{name: measured})
    assert wrong_result.status == "fail" and "Hint:" in str(wrong_result), wrong_result
    assert check(eid, ..., **{name: measured}).status == "not done"  # the stub as committed
    assert check(eid, answer, **{name: None}).status == "not done"  # measurement not run yet


def test_the_notebooks_hold_every_exercise_as_its_cells_write_it():
    found = {}
    for path in NOTEBOOKS:
        nb = json.loads(path.read_text())
        sources = ["".join(c["source"]) for c in nb["cells"]]
        for eid, cell in exercise_cells(nb):
            found[eid] = path.name
            assert "".join(cell["source"]) == exercise_source(eid, solved=False), (path.name, eid)
            assert path.name.startswith(f"0{eid.split('.')[0]}_"), (path.name, eid)
            i = nb["cells"].index(cell)
            assert sources[i - 1].endswith(prompt_markdown(eid)), (path.name, eid)  # its prompt
            if EXERCISES[eid].kind == "predict":  # its check after the measuring cell
                later = [c for c in nb["cells"][i + 2 :] if c["metadata"].get("exercise_check")]
                assert "".join(later[0]["source"]) == CELLS[eid].check, (path.name, eid)
    assert set(found) == set(EXERCISES)


def test_the_solved_notebooks_swap_each_stub_for_its_solution():
    nb = json.loads(NOTEBOOKS[0].read_text())
    solved = solve_notebook(nb)
    for eid, cell in exercise_cells(solved):
        assert "".join(cell["source"]) == exercise_source(eid, solved=True)
        assert CELLS[eid].solution in exercise_source(eid, solved=True)
        assert "hide-input" in cell["metadata"]["tags"]  # the book folds the solution away
        assert cell["metadata"]["mystnb"] == SOLUTION_PROMPTS


def test_the_written_solved_notebooks_label_each_solution_show_solution(tmp_path):
    """The book's toggle of a folded solution reads "Show solution" / "Hide solution" (MyST-NB's
    cell-level code_prompt_show / _hide), not "Show code cell source"; no other cell is
    relabelled, and the students' version carries no label."""
    solved = write_versions(ROOT / "notebooks", tmp_path / "solved", solved=True)
    student = write_versions(ROOT / "notebooks", tmp_path / "student", solved=False)
    assert len(solved) == len(NOTEBOOKS) == len(student)
    labelled = 0
    for path in solved:
        for cell in json.loads(path.read_text())["cells"]:
            mystnb = cell.get("metadata", {}).get("mystnb", {})
            if cell["metadata"].get("exercise"):
                assert mystnb.get("code_prompt_show") == "Show solution", (path.name, cell)
                assert mystnb.get("code_prompt_hide") == "Hide solution", (path.name, cell)
                assert "hide-input" in cell["metadata"]["tags"]
                labelled += 1
            else:
                assert "code_prompt_show" not in mystnb, path.name
    assert labelled == len(EXERCISES)
    for path in student:
        for cell in json.loads(path.read_text())["cells"]:
            assert "code_prompt_show" not in cell.get("metadata", {}).get("mystnb", {}), path.name


def test_a_wrong_then_a_right_answer_in_a_kernel(tmp_path):
    """As a newcomer would in notebook 01: its first exercise's cell, answered wrongly, then
    rightly, executed by a real kernel."""
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    nb = json.loads(NOTEBOOKS[0].read_text())
    eid, cell = next(exercise_cells(nb))
    stub = "".join(cell["source"])
    wrong = stub.replace(
        "    raise NotImplementedError  # your code here",
        "    a = 1.0 / (1.0 + g * dt)\n    lp = a * lp + (1.0 - a) * theta\n    return lp, g * (lp - theta)",
    )
    right = CELLS[eid].solution + "\n\n" + CELLS[eid].check
    cells = [
        nbformat.v4.new_code_cell("import numpy as np\nfrom bimode_edu.exercises import check"),
        nbformat.v4.new_code_cell(wrong),
        nbformat.v4.new_code_cell(right),
    ]
    run = nbformat.v4.new_notebook(cells=cells)
    nbclient.NotebookClient(run, timeout=120, kernel_name="python3").execute()

    def shown(c):
        return "".join(o.get("data", {}).get("text/plain", "") for o in c.outputs)

    assert "✗ Exercise 1.1" in shown(run.cells[1])
    assert "velocity (rad/s): expected 0.566, got -0.566" in shown(run.cells[1])
    assert "Hint:" in shown(run.cells[1])
    assert "✓ Exercise 1.1" in shown(run.cells[2])


def test_a_hang_an_exit_and_a_vandal_in_a_kernel_leave_it_working():
    """In a real kernel (where a cell runs in the main thread, under the alarm): an answer that
    never returns is stopped, sys.exit() is reported, an answer that changes its arguments leaves
    the cases as they were; then the right answer passes in the same kernel."""
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    sources = [
        "import os, sys\nimport numpy as np\nfrom bimode_edu.exercises import check\n"
        "os.environ['BIMODE_EDU_TIME_LIMIT'] = '0.5'",
        "def hangs(lp, theta, g, dt):\n    while True:\n        pass\n\ncheck('1.1', hangs)",
        "check('1.1', lambda *a: sys.exit())",
        "def vandal(lp, theta, g, dt):\n    np.asarray(theta)[...] = 7\n    return 0.0, 0.0\n\n"
        "check('1.1', vandal)",
        CELLS["1.1"].solution + "\n\n" + CELLS["1.1"].check,
    ]
    run = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(s) for s in sources])
    nbclient.NotebookClient(run, timeout=60, kernel_name="python3").execute()

    def shown(c):
        return "".join(o.get("data", {}).get("text/plain", "") for o in c.outputs)

    assert "did not return within 0.5 s" in shown(run.cells[1]), run.cells[1].outputs
    assert "may still be running" not in shown(run.cells[1])  # stopped, not left running
    assert "your function raised SystemExit" in shown(run.cells[2]), run.cells[2].outputs
    assert "✗ Exercise 1.1" in shown(run.cells[3])
    assert "✓ Exercise 1.1" in shown(run.cells[4]), run.cells[4].outputs


def _names(source: str) -> tuple[set[str], set[str]]:
    """(names the code reads, names it binds), from its syntax tree."""
    import ast

    tree = ast.parse(source)
    read, bound = set(), set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Name):
            (read if isinstance(node.ctx, ast.Load) else bound).add(node.id)
        elif isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            bound.add(node.name)
        elif isinstance(node, ast.arg):
            bound.add(node.arg)
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            bound.update((a.asname or a.name).split(".")[0] for a in node.names)
    return read, bound


def test_every_solution_reads_only_what_the_cells_above_it_define():
    """The solved notebook runs top to bottom: a solution that reads a later cell's variable (as
    8.3's once read the table it came before) fails the book's build, not the quick tests."""
    import builtins

    for path in NOTEBOOKS:
        nb = solve_notebook(json.loads(path.read_text()))
        defined = set(dir(builtins))
        for cell in nb["cells"]:
            if cell["cell_type"] != "code":
                continue
            source = "".join(cell["source"])
            if cell["metadata"].get("exercise"):
                read, bound = _names(source)
                missing = read - bound - defined
                assert not missing, (path.name, cell["metadata"]["exercise"], sorted(missing))
            defined |= _names(source)[1]


# --- what the grader and the other commands print: each status said once ---------------------------
_DOUBLED = re.compile(r"\b(\w+(?: \w+)?) \1\b", re.IGNORECASE)


def test_list_solve_and_student_print_no_doubled_word(tmp_path, capsys):
    """The commands as a teacher runs them (``grade``'s lines: tests/test_grader.py)."""
    from bimode_edu.cli import main

    printed = []
    assert main(["exercises", "list"]) == 0
    for action in ("solve", "student"):
        src = ["--from", str(ROOT / "notebooks")]  # the checkout's (a wheel holds none)
        assert main(["exercises", action, "--out", str(tmp_path / action), *src]) == 0
    printed.append(capsys.readouterr().out)
    for text in printed:
        for line in text.splitlines():
            assert not _DOUBLED.search(line), line


def test_no_check_message_doubles_a_word():
    texts = [str(check(e, _m(s))) for e, ms in MUTANTS.items() for _, s in ms]
    texts += [str(check(e, ...)) for e in EXERCISES] + [
        str(check(e, _solution(e))) for e in IMPLEMENT
    ]
    for text in texts:
        for line in text.splitlines():
            assert not _DOUBLED.search(line), line


# ------------------------------------------- solve / student: refusals in one line, all or nothing
def _exercises_cli(argv: list[str], capsys) -> tuple[int, str]:
    """``bimode-edu exercises ARGV``: (exit code, what it printed to stderr, stripped)."""
    from bimode_edu.cli import main

    capsys.readouterr()
    if argv[0] in ("solve", "student") and "--from" not in argv:  # (a wheel holds none)
        argv = [*argv, "--from", str(ROOT / "notebooks")]
    code = main(["exercises", *argv])
    return code, capsys.readouterr().err.strip()


def _entries(folder: Path) -> list[str]:
    """Every entry of ``folder``, hidden ones (a temporary folder) included."""
    return sorted(p.name for p in folder.iterdir())


def _source_copy(tmp_path: Path) -> Path:
    src = tmp_path / "src"
    src.mkdir()
    for path in NOTEBOOKS:
        (src / path.name).write_bytes(path.read_bytes())
    return src


def test_solve_and_student_refuse_notebooks_already_in_out_unless_force(tmp_path, capsys):
    out = tmp_path / "mine"
    assert _exercises_cli(["student", "--out", str(out)], capsys)[0] == 0
    answers = out / NOTEBOOKS[0].name
    answers.write_text('{"cells": [], "my": "answers"}')
    names = ", ".join(p.name for p in NOTEBOOKS)
    for action in ("student", "solve"):
        assert _exercises_cli([action, "--out", str(out)], capsys) == (
            2,
            f"bimode-edu exercises: error: --out {out} already holds {names}; choose an empty "
            "folder, or pass --force to overwrite them (nothing was written)",
        )
        assert json.loads(answers.read_text())["my"] == "answers"
    assert _exercises_cli(["solve", "--out", str(out), "--force"], capsys)[0] == 0
    assert "my" not in json.loads(answers.read_text())
    assert _entries(out) == [p.name for p in NOTEBOOKS]


@pytest.mark.parametrize("force", [False, True])
def test_a_full_disk_during_solve_leaves_none_of_the_notebooks(
    tmp_path, monkeypatch, capsys, force
):
    """The disk fills up at the 6th of the 8 notebooks: none of them is left in --out (the old
    code left 5), nor a temporary file; with --force the notebooks already there stay as they were."""
    import errno

    out = tmp_path / "solved"
    if force:
        assert _exercises_cli(["student", "--out", str(out)], capsys)[0] == 0
    before = {p.name: p.read_bytes() for p in out.glob("*")} if force else {}
    real, written = Path.write_bytes, []

    def full_at_the_sixth(self, data):
        if ".ipynb." in self.name:
            if len(written) == 5:
                raise OSError(errno.ENOSPC, "No space left on device")
            written.append(self.name)
        return real(self, data)

    monkeypatch.setattr(Path, "write_bytes", full_at_the_sixth)
    argv = ["solve", "--out", str(out), *(["--force"] if force else [])]
    assert _exercises_cli(argv, capsys) == (
        2,
        f"bimode-edu exercises: error: {out}: the disk is full (No space left on device) while "
        f"writing {NOTEBOOKS[5].name}, notebook 6 of 8; none of the 8 notebooks was kept",
    )
    monkeypatch.undo()
    if force:
        assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    else:
        assert not out.exists()  # the folder it made, removed: nothing of the run is left


def test_an_exercise_id_solve_does_not_know_is_one_line_naming_it(tmp_path, capsys):
    src = _source_copy(tmp_path)
    path = src / NOTEBOOKS[2].name
    nb = json.loads(path.read_text())
    next(cell for _, cell in exercise_cells(nb))["metadata"]["exercise"] = "9.9"
    path.write_text(json.dumps(nb))
    out = tmp_path / "solved"
    known = ", ".join(EXERCISES)
    assert _exercises_cli(["solve", "--from", str(src), "--out", str(out)], capsys) == (
        2,
        f"bimode-edu exercises: error: {path}: a cell is exercise '9.9', not one of the {len(EXERCISES)} known "
        f"({known}); nothing was written",
    )
    assert not out.exists()
    # solve takes no ids: one given is refused, not ignored
    assert _exercises_cli(["solve", "9.9", "--out", str(out)], capsys) == (
        2,
        "bimode-edu exercises: error: exercises solve: takes no exercise ids or notebooks (got "
        "9.9); it writes every notebook of --from, each exercise solved, into --out",
    )
    assert not out.exists()


def test_a_truncated_notebook_in_solve_from_is_named(tmp_path, capsys):
    src = _source_copy(tmp_path)
    path = src / NOTEBOOKS[1].name
    path.write_bytes(path.read_bytes()[:500])
    try:
        json.loads(path.read_text())
    except json.JSONDecodeError as err:
        reason = str(err)
    out = tmp_path / "solved"
    assert _exercises_cli(["solve", "--from", str(src), "--out", str(out)], capsys) == (
        2,
        f"bimode-edu exercises: error: {path}: not a readable notebook (not valid JSON: {reason}); "
        "nothing was written",
    )
    assert not out.exists()  # the first notebook is not written either


# --- the closed-loop exercises: the student's earlier function inside the real system ---------------
LOOP = [e for e, x in EXERCISES.items() if x.kind == "closed-loop"]


def _earlier(eid: str):
    """The reference solution of the exercise whose function closed-loop ``eid`` runs."""
    return _solution(loops.RUNS[eid])


def test_at_least_six_closed_loop_exercises_each_after_the_one_it_runs():
    assert len(LOOP) >= 6 and set(loops.RUNS) == set(LOOP)
    order = list(EXERCISES)
    for eid in LOOP:
        earlier = loops.RUNS[eid]
        assert EXERCISES[earlier].kind == "implement", eid
        assert earlier.split(".")[0] == eid.split(".")[0], eid  # the same notebook
        assert order.index(earlier) < order.index(eid), eid
        assert f'check("{eid}", {answer_name(earlier)})' == CELLS[eid].check, eid
        assert CELLS[eid].stub == CELLS[eid].solution  # nothing new to write
        assert EXERCISES[eid].time_limit_s and EXERCISES[eid].time_limit_s > 10.0


def answer_name(eid: str) -> str:
    from bimode_edu.exercises.grader import answer_of

    return answer_of(eid).name


@pytest.mark.parametrize("eid", LOOP)
def test_a_closed_loop_passes_with_the_reference_and_is_not_done_with_the_stub(eid):
    """The earlier exercise's reference solution drives the system as the library does; the
    earlier exercise's stub makes the check say "not done yet", naming the exercise to solve,
    and its helper still runs the library's side and draws it (so an unsolved notebook runs to
    its end)."""
    import matplotlib

    matplotlib.use("Agg")
    import time

    start = time.perf_counter()
    result = check(eid, _earlier(eid))
    assert result.passed, result
    assert time.perf_counter() - start < EXERCISES[eid].time_limit_s

    def stub(*args):
        raise NotImplementedError  # your code here

    result = check(eid, stub)
    assert result.status == "not done", result
    assert f"solve exercise {loops.RUNS[eid]} first" in str(result), result
    helper = LOOP_HELPERS[eid]
    run = helper(stub)
    assert run.not_done and run.yours is None and run.library is not None
    import matplotlib.pyplot as plt

    fig = run.figure()
    assert fig.axes and "solve exercise" in fig._suptitle.get_text()
    plt.close(fig)
    fig = helper(_earlier(eid)).figure()
    assert fig.axes and "solve exercise" not in fig._suptitle.get_text()
    plt.close(fig)
    assert check(eid, EXERCISES[eid].reference).passed  # the library's own function


LOOP_HELPERS = {
    "1.5": lambda fn: loops.pair_with(observer_step=fn),
    "1.6": lambda fn: loops.pair_with(follower_law=fn),
    "2.3": loops.count_on_demonstrations,
    "3.4": loops.features_on_demonstrations,
    "3.5": loops.lines_of_demonstrations,
    "6.4": loops.rollout_with,
    "7.3": loops.effects_on_table,
}

_HAS = "{'decoder_conditioning':{'decoder-conditioned','bimode'},'use_zu':{'baseline','decoder-conditioned'}}"
#: Wrong answers whose own exercise may or may not catch them, each of which the closed loop must
#: reject: a sign, a channel or a term left out, a weighting reversed, a count off by one on some
#: trials.
LOOP_MUTANTS = {
    "1.5": [
        (
            "observer sign",
            "def f(lp,u,v,jn,g,dt):\n a=1/(1+g*dt); m=jn*g*v\n lp=a*lp+(1-a)*(u+m)\n return lp, lp+m",
        ),
        (
            "u alone filtered",
            "def f(lp,u,v,jn,g,dt):\n a=1/(1+g*dt); m=jn*g*v\n lp=a*lp+(1-a)*u\n return lp, lp-m",
        ),
        (
            "scalars only",
            "def f(lp,u,v,jn,g,dt):\n a=1/(1+g*dt); m=jn*g*float(v)\n lp=a*lp+(1-a)*(u+m)\n return lp, lp-m",
        ),
    ],
    "1.6": [
        (
            "no force channel",
            "def f(kp,kd,kf,thl,thf,vl,vf,tl,tf,d):\n return kp*(thl-thf)+kd*(vl-vf)+d",
        ),
        (
            "no DOB",
            "def f(kp,kd,kf,thl,thf,vl,vf,tl,tf,d):\n return kp*(thl-thf)+kd*(vl-vf)-kf*(tl+tf)",
        ),
        (
            "force channel on the difference",
            "def f(kp,kd,kf,thl,thf,vl,vf,tl,tf,d):\n return kp*(thl-thf)+kd*(vl-vf)-kf*(tl-tf)+d",
        ),
    ],
    "2.3": [
        (
            "each pass counted",
            "def f(t,x):\n from bimode_edu.task.metrics import detect_strokes\n return 2*detect_strokes(t,x).count",
        ),
        (
            "one fewer on the slow trials",
            "def f(t,x):\n from bimode_edu.task.metrics import detect_strokes\n return detect_strokes(t,x).count-int(t[-1]-t[0]>15)",
        ),
    ],
    "3.4": [
        (
            "mean per stroke",
            "def f(t,p,b):\n return float(np.mean([np.mean(p[(t>=s)&(t<e)],axis=0) for s,e in zip(b[:-1],b[1:])]))",
        ),
        (
            "Joint2 only",
            "def f(t,p,b):\n return float(np.mean([np.median(p[(t>=s)&(t<e),0]) for s,e in zip(b[:-1],b[1:])]))",
        ),
    ],
    "3.5": [
        (
            "R as the standard deviation",
            "def f(x,y):\n x,y=np.asarray(x,float),np.asarray(y,float); a,b=np.polyfit(x,y,1)\n return a,b,y.std()",
        ),
        (
            "R of the level means",
            "def f(x,y):\n x,y=np.asarray(x,float),np.asarray(y,float); u=np.unique(x); m=np.array([y[x==v].mean() for v in u]); a,b=np.polyfit(u,m,1)\n return a,b,np.ptp(m)",
        ),
    ],
    "6.4": [
        (
            "reversed weights",
            "def f(p,m):\n w=np.exp(-m*np.arange(len(p)))[::-1]\n return (w[:,None]*p).sum(0)/w.sum()",
        ),
        ("the newest prediction only", "def f(p,m):\n return np.asarray(p)[-1]"),
        (
            "a sum, not a mean",
            "def f(p,m):\n w=np.exp(-m*np.arange(len(p)))\n return (w[:,None]*p).sum(0)",
        ),
    ],
    "7.3": [
        (
            "without minus with",
            f"def f(v,fac):\n has={_HAS}[fac]\n return float(np.mean([x for k,x in v.items() if k not in has])-np.mean([x for k,x in v.items() if k in has]))",
        ),
        (
            "the factors swapped",
            f"def f(v,fac):\n has={_HAS}['use_zu' if fac=='decoder_conditioning' else 'decoder_conditioning']\n return float(np.mean([x for k,x in v.items() if k in has])-np.mean([x for k,x in v.items() if k not in has]))",
        ),
    ],
}


def test_every_closed_loop_exercise_keeps_two_mutants():
    assert set(LOOP_MUTANTS) == set(LOOP)
    assert all(len(ms) >= 2 for ms in LOOP_MUTANTS.values())


@pytest.mark.parametrize(
    ("eid", "name", "source"), [(e, n, s) for e, ms in LOOP_MUTANTS.items() for n, s in ms]
)
def test_every_closed_loop_mutant_is_rejected_with_what_differs_and_a_hint(eid, name, source):
    result = check(eid, _m(source))
    assert result.status == "fail", f"{eid}: the mutant '{name}' passed"
    text = str(result)
    assert text.startswith(f"✗ Exercise {eid}") and "Hint:" in text, text
    assert ("expected" in text and "got" in text) or "raised" in text or "stopped" in text, text
    assert "Traceback" not in text and not _DOUBLED.search(text.splitlines()[0]), text


def test_a_closed_loop_answer_that_raises_or_returns_garbage_is_one_line():
    def broken(lp, u, velocity, jn, g, dt):
        return lp / 0.0 + u["x"]

    text = str(check("1.5", broken))
    assert text.startswith("✗ Exercise 1.5") and "your observer_step raised" in text, text
    text = str(check("6.4", lambda predictions, m: "yes"))
    assert "your ensemble_step returned" in text and "text" in text, text
    text = str(check("7.3", lambda values, factor: None))
    assert "your main_effect returned None" in text, text
    assert check("1.5", 3.0).status == "fail"  # not a function


def test_the_default_paths_are_unchanged_by_the_hooks():
    """A hook given: the library's own functions through it give the library's run."""
    import functools

    from bimode_edu.control import teleop
    from bimode_edu.control.bilateral import BilateralController

    plain = teleop.free_motion(duration=0.6)
    hooked = teleop.free_motion(
        duration=0.6,
        controller=functools.partial(
            BilateralController, observer_step=control._observer_reference
        ),
    )
    assert np.allclose(plain.recording.theta_true, hooked.recording.theta_true, atol=1e-9)
    assert np.abs(plain.recording.tau - hooked.recording.tau).max() < 1e-9


def test_solve_without_from_where_no_notebooks_are_says_to_pass_from(tmp_path, monkeypatch, capsys):
    """An installed wheel holds no notebooks: ``solve`` says where it looked and what to pass."""
    from bimode_edu import cli
    from bimode_edu.runtime import files

    monkeypatch.setattr(files, "PACKAGE", tmp_path / "site-packages" / "bimode_edu")
    monkeypatch.chdir(tmp_path)
    code, err = _exercises_cli(["solve", "--out", str(tmp_path / "out"), "--from", ""], capsys)
    assert cli is not None and code == 2
    assert err == (
        f"bimode-edu exercises: error: no notebooks in {tmp_path / 'site-packages' / 'notebooks'}"
        " nor ./notebooks (an installed package does not hold them): pass --from DIR, the "
        "notebooks/ folder of a checkout"
    )
