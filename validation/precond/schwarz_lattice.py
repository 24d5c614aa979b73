# A flat in-plane lattice model of the near-field local part (src/solve/precond/nearfield.rs):
# n x n square lattice of spacing h = kh / kappa, the 2x2 in-plane regularized Stokeslet M,
# the weighted Schwarz inverse Z of patches of radius rad / kappa (bump weights as in
# nearfield.rs), a lattice-Laplacian stiffness K and L = diag(1, -1). Prints the spread of
# eig(M / m0) and of eig(Z M), and of eig(J P^-1) for J = L + c M K, P = L + c m0 K (self) or
# L + c Z^-1 K (near). No coarse level, no out-of-plane modes, no geometric term: a toy.
# Output: results/third/schwarz_lattice.txt. Run: python3 validation/precond/schwarz_lattice.py
import numpy as np, math
from math import erf
verf=np.vectorize(erf)
kap=1.0
def G(dx,dy):
    r2=dx*dx+dy*dy; r=np.sqrt(r2); s=kap*r
    with np.errstate(divide='ignore',invalid='ignore'):
        a=verf(s)/(8*np.pi*r)+kap*np.exp(-s*s)/(4*np.pi**1.5)
        b=(verf(s)/(8*np.pi*r)-kap*np.exp(-s*s)/(4*np.pi**1.5))/r2
    a=np.where(r2==0,kap/(2*np.pi**1.5),a); b=np.where(r2<1e-30,0,b)
    return a+b*dx*dx, b*dx*dy, a+b*dy*dy
def run(kh, n=22, rad=2.0, eps=0.0):
    h=kh/kap
    ij=np.array([(i,j) for i in range(n) for j in range(n)]); X=ij*h; N=len(X)
    dx=X[:,0][:,None]-X[:,0][None,:]; dy=X[:,1][:,None]-X[:,1][None,:]
    gxx,gxy,gyy=G(dx,dy)
    M=np.zeros((2*N,2*N)); M[0::2,0::2]=gxx; M[0::2,1::2]=gxy; M[1::2,0::2]=gxy; M[1::2,1::2]=gyy
    m0=kap/(2*np.pi**1.5)
    # lattice Laplacian stiffness K (positive), per component
    A=np.zeros((N,N))
    for p,(i,j) in enumerate(ij):
        for di,dj in [(1,0),(-1,0),(0,1),(0,-1)]:
            a,b=i+di,j+dj
            if 0<=a<n and 0<=b<n:
                q=a*n+b; A[p,p]+=1; A[p,q]-=1
    K=np.kron(A,np.eye(2))/h**2*h*h  # nodal force ~ T * laplacian * area -> T*(stencil)
    Lm=np.kron(np.eye(N),np.diag([1.0,-1.0]))
    # Schwarz Z
    rho=max(rad/kap,1.25*h); d=np.sqrt(dx*dx+dy*dy)
    S=np.zeros(N); pats=[]
    for i in range(N):
        idx=np.where(d[i]<rho)[0]; w=1-(d[i,idx]/rho)**2; pats.append((idx,w)); S[idx]+=w*w
    Z=np.zeros((2*N,2*N))
    for i in range(N):
        idx,w=pats[i]; w=w/np.sqrt(S[idx]); dof=np.ravel(np.column_stack([2*idx,2*idx+1]))
        Mi=M[np.ix_(dof,dof)]+eps*m0*np.eye(len(dof)); W=np.repeat(w,2)
        Z[np.ix_(dof,dof)]+= (W[:,None]*np.linalg.inv(Mi)*W[None,:])
    ev=np.linalg.eigvalsh(M)/m0
    ez=np.sort(np.real(np.linalg.eigvals(Z@M)))
    print(f"kh={kh} rad={rad} eps={eps}: eig M/m0 [{ev.min():.2e},{ev.max():.2e}]  eig ZM [{ez.min():.2e},{ez.max():.2e}] frac(ZM<0.1)={np.mean(ez<0.1):.2f} frac>10={np.mean(ez>10):.2f}")
    for c in [1.0, 100.0]:
        J=Lm+M@K*c
        for name,P in [("self",Lm+m0*K*c),("near",Lm+np.linalg.solve(Z,K*c))]:
            e=np.linalg.eigvals(J@np.linalg.inv(P))
            print(f"   c={c} {name}: |eig| range [{np.abs(e).min():.2e},{np.abs(e).max():.2e}] Re<0: {np.mean(e.real<0):.3f}  |eig-1|>0.9: {np.mean(np.abs(e-1)>0.9):.3f}")
for kh in [1.09,0.78,0.55]:
    run(kh)

