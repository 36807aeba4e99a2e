"""How sensitive the sandwich case's slope-change row is: an approximate replica (standard
library only) of its continuous two-segment (hinge) least-squares fit of the probe pressure
history (centred 5-sample mean, window 2 ms to the model's fill, 150 break times), refitted
after smooth random shape changes of 2 % rms (6 half-sine modes) and after reshuffling the
run's own residuals. README, "Sandwich moulding (paper 5.3)", session 11, item 5."""
import csv, math, random
import sys
# usage: python3 docs/analysis/hinge_sensitivity.py RUN/history.csv [window_end_s]
# (a sandwich run's history; the window ends at the 1D model's fill time, 0.0527 s for the deck)
path = sys.argv[1] if len(sys.argv) > 1 else 'history.csv'
t_end = float(sys.argv[2]) if len(sys.argv) > 2 else 0.0527
r=list(csv.DictReader(open(path)))
t=[float(x['time_s']) for x in r]; p=[float(x['probe_pressure_mean_Pa']) for x in r]
n=len(p); pf=[sum(p[max(0,i-2):i+3])/len(p[max(0,i-2):i+3]) for i in range(n)]
idx=[i for i in range(n) if 0.002<t[i]<t_end]
tt=[t[i] for i in idx]; pp=[pf[i] for i in idx]
def solve3(A,b):
    import copy
    M=[A[i][:]+[b[i]] for i in range(3)]
    for c in range(3):
        piv=max(range(c,3),key=lambda k:abs(M[k][c])); M[c],M[piv]=M[piv],M[c]
        for k in range(3):
            if k!=c:
                f=M[k][c]/M[c][c]
                for j in range(c,4): M[k][j]-=f*M[c][j]
    return [M[i][3]/M[i][i] for i in range(3)]
def fitat(tb,y):
    cols=[[1.0]*len(tt),[x-tb for x in tt],[max(x-tb,0.0) for x in tt]]
    A=[[sum(a*b for a,b in zip(cols[i],cols[j])) for j in range(3)] for i in range(3)]
    b=[sum(a*v for a,v in zip(cols[i],y)) for i in range(3)]
    c=solve3(A,b)
    f=[c[0]+c[1]*cols[1][k]+c[2]*cols[2][k] for k in range(len(tt))]
    return sum((u-v)**2 for u,v in zip(f,y)),f
def hinge(y,grid=150):
    best=None
    for g in range(grid):
        tb=tt[3]+(tt[-4]-tt[3])*g/(grid-1)
        e,f=fitat(tb,y)
        if best is None or e<best[0]: best=(e,tb,f)
    return best
e,tb,fit=hinge(pp)
res=[a-b for a,b in zip(pp,fit)]
rms=math.sqrt(sum(x*x for x in res)/len(res)); prms=math.sqrt(sum(x*x for x in pp)/len(pp))
print("hinge %.5f s, residual rms %.0f Pa (%d samples)"%(tb,rms,len(tt)))
random.seed(1)
def stats(v):
    m=sum(v)/len(v); s=math.sqrt(sum((x-m)**2 for x in v)/len(v)); v=sorted(v)
    return m,s,v[len(v)//20],v[-len(v)//20-1]
L=tt[-1]-tt[0]
sh=[]
for k in range(60):
    a=[random.gauss(0,1) for j in range(6)]
    pert=[sum(a[j]*math.sin((j+1)*math.pi*(x-tt[0])/L) for j in range(6)) for x in tt]
    sc=0.02*prms/math.sqrt(sum(q*q for q in pert)/len(pert))
    sh.append(hinge([f+sc*q for f,q in zip(fit,pert)])[1])
m,s,lo,hi=stats(sh)
print("smooth 2 %% rms shape perturbations of the fitted curve: hinge mean %.5f, std %.5f s (%.1f %%), 5-95 %%: %.5f-%.5f"%(m,s,100*s/tb,lo,hi))
nz=[]
for k in range(60):
    rr=res[:]; random.shuffle(rr)
    nz.append(hinge([f+q for f,q in zip(fit,rr)])[1])
m,s,lo,hi=stats(nz)
print("the run's residuals reshuffled: hinge std %.5f s (%.1f %%), 5-95 %%: %.5f-%.5f"%(s,100*s/tb,lo,hi))
