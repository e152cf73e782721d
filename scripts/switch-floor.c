// The floor of a process switch on this machine: N processes pass a token around a ring of futex
// words in shared memory, so every hop is one wake-up, one context switch into another address
// space and one futex wait; each process also reads K of its own pages, STRIDE bytes apart, per
// hop. Prints the time per hop.
//
//   gcc -O2 -o /tmp/switch-floor scripts/switch-floor.c
//   taskset -c 0 /tmp/switch-floor 1000 30 0 4096       # 1000 processes, one CPU: the bare switch
//   taskset -c 0 /tmp/switch-floor 1000 30 50 2097152   # ... and 50 pages in 50 page tables
//
// A robot's tick is at least one such hop (docs/benchmarks.md, "Scale").
#define _GNU_SOURCE
#include <stdio.h>
#include <stdlib.h>
#include <stdint.h>
#include <unistd.h>
#include <time.h>
#include <sys/mman.h>
#include <sys/wait.h>
#include <sys/syscall.h>
#include <linux/futex.h>
#include <stdatomic.h>
static long fx(atomic_int *w, int op, int v) { return syscall(SYS_futex, w, op, v, NULL, NULL, 0); }
int main(int argc, char **argv) {
  int n = atoi(argv[1]), laps = atoi(argv[2]), k = atoi(argv[3]); long stride = atol(argv[4]);
  atomic_int *w = mmap(NULL, 64 * (n + 1), PROT_READ | PROT_WRITE, MAP_SHARED | MAP_ANONYMOUS, -1, 0);
  for (int i = 0; i < n; i++) {
    if (fork() == 0) {
      char *buf = mmap(NULL, stride * (k + 1), PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS | MAP_NORESERVE, -1, 0);
      for (int j = 0; j < k; j++) buf[j * stride] = 1;
      atomic_int *me = &w[16 * i], *next = &w[16 * ((i + 1) % n)];
      volatile char acc = 0;
      for (int l = 0; l < laps; l++) {
        while (atomic_load(me) == 0) fx(me, FUTEX_WAIT, 0);
        atomic_store(me, 0);
        for (int j = 0; j < k; j++) acc += ((volatile char *)buf)[j * stride];
        atomic_store(next, 1); fx(next, FUTEX_WAKE, 1);
      }
      _exit(0);
    }
  }
  usleep(300000);
  struct timespec a, b; clock_gettime(CLOCK_MONOTONIC, &a);
  atomic_store(&w[0], 1); fx(&w[0], FUTEX_WAKE, 1);
  for (int i = 0; i < n; i++) wait(NULL);
  clock_gettime(CLOCK_MONOTONIC, &b);
  double ns = (b.tv_sec - a.tv_sec) * 1e9 + (b.tv_nsec - a.tv_nsec);
  printf("n %d k %d stride %ld: %.0f ns per hop\n", n, k, stride, ns / ((double)n * laps));
}
