# The symbol (Fourier transform on the lattice) of the regularized Stokeslet, in-plane xx
# component over m0, on a square lattice at kappa h = 0.55 (kappa = 1), for a mode of
# wavenumber f * pi / h along x, along y and along the diagonal: "full" is the lattice sum
# (tapered beyond 40 / kappa), "win" the kernel times a compact window of radius rho / kappa
# (poly3: (1 - r^2/rho^2)^3, gauss: exp(-2 r^2 / rho^2) cut at 2 rho, poly6). Output:
# results/third/window_symbol.txt. Run: python3 validation/precond/window_symbol.py
import numpy as np, math
from math import erf
k=1.0; h=0.55
def coef(r2):
    r=np.sqrt(r2); s=k*r
    erfv=np.vectorize(erf)(s)
    with np.errstate(divide='ignore',invalid='ignore'):
        a=erfv/(8*np.pi*r)+k*np.exp(-s*s)/(4*np.pi**1.5)
        b=(erfv/(8*np.pi*r)-k*np.exp(-s*s)/(4*np.pi**1.5))/r2
    a=np.where(r2==0,k/(2*np.pi**1.5),a); b=np.where(r2==0,0,b)
    return a,b
N=int(40/h)
ii,jj=np.meshgrid(np.arange(-N,N+1),np.arange(-N,N+1),indexing='ij')
x=ii*h;y=jj*h;r2=x*x+y*y
a,b=coef(r2)
gxx=a+b*x*x
m0=k/(2*np.pi**1.5)
Rfull=40.0
taper=np.where(r2<(Rfull)**2,(1-r2/Rfull**2)**4,0)
def sym(w,kx,ky):
    return np.sum(w*gxx*np.cos(kx*x+ky*y))/m0
for rho in [2.0,3.0]:
  print("rho",rho)
  for name,w in [("poly3",np.where(r2<rho**2,(1-r2/rho**2)**3,0)),("gauss",np.where(r2<(2*rho)**2,np.exp(-2*r2/rho**2),0)), ("poly6",np.where(r2<rho**2,(1-r2/rho**2)**6,0))]:
    out=[]
    for f in [0.05,0.1,0.2,0.3,0.5,0.7,1.0]:
        kk=f*np.pi/h
        for (kx,ky) in [(kk,0),(0,kk),(kk,kk)]:
            out.append((f,kx>0 and ky>0, sym(taper,kx,ky), sym(w,kx,ky)))
    print(name); [print("  f=%.2f diag=%d full=%.3e win=%.3e ratio=%.3f"%(f,d,s1,s2,s2/s1)) for f,d,s1,s2 in out]
