#include <stdio.h>
#include <time.h>
#include <immintrin.h>
static double now(void){struct timespec a; clock_gettime(CLOCK_THREAD_CPUTIME_ID,&a); return a.tv_sec+1e-9*a.tv_nsec;}
int main(void){
  long n=200000000;
  __m256d x0=_mm256_set1_pd(1.1),x1=_mm256_set1_pd(1.2),x2=_mm256_set1_pd(1.3),x3=_mm256_set1_pd(1.4);
  __m256d one=_mm256_set1_pd(1.0), e=_mm256_set1_pd(1e-12);
  __m256d s0=one,s1=one,s2=one,s3=one;
  double t=now();
  for(long i=0;i<n;i+=4){ s0=_mm256_add_pd(s0,_mm256_sqrt_pd(x0)); s1=_mm256_add_pd(s1,_mm256_sqrt_pd(x1)); s2=_mm256_add_pd(s2,_mm256_sqrt_pd(x2)); s3=_mm256_add_pd(s3,_mm256_sqrt_pd(x3)); x0=_mm256_add_pd(x0,e);x1=_mm256_add_pd(x1,e);x2=_mm256_add_pd(x2,e);x3=_mm256_add_pd(x3,e);}
  double ts=now()-t; t=now();
  for(long i=0;i<n;i+=4){ s0=_mm256_add_pd(s0,_mm256_div_pd(one,x0)); s1=_mm256_add_pd(s1,_mm256_div_pd(one,x1)); s2=_mm256_add_pd(s2,_mm256_div_pd(one,x2)); s3=_mm256_add_pd(s3,_mm256_div_pd(one,x3)); x0=_mm256_add_pd(x0,e);x1=_mm256_add_pd(x1,e);x2=_mm256_add_pd(x2,e);x3=_mm256_add_pd(x3,e);}
  double td=now()-t; t=now();
  for(long i=0;i<n;i+=4){ s0=_mm256_add_pd(s0,_mm256_div_pd(one,_mm256_sqrt_pd(x0))); s1=_mm256_add_pd(s1,_mm256_div_pd(one,_mm256_sqrt_pd(x1))); s2=_mm256_add_pd(s2,_mm256_div_pd(one,_mm256_sqrt_pd(x2))); s3=_mm256_add_pd(s3,_mm256_div_pd(one,_mm256_sqrt_pd(x3))); x0=_mm256_add_pd(x0,e);x1=_mm256_add_pd(x1,e);x2=_mm256_add_pd(x2,e);x3=_mm256_add_pd(x3,e);}
  double tb=now()-t;
  double s[4]; _mm256_storeu_pd(s,_mm256_add_pd(_mm256_add_pd(s0,s1),_mm256_add_pd(s2,s3)));
  printf("ns per ymm op: sqrt %.3f div %.3f sqrt+div %.3f (chk %g)\n", ts/n*1e9, td/n*1e9, tb/n*1e9, s[0]);
}
