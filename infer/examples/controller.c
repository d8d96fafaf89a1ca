/* A 400 Hz controller loop in plain C over the plies C API: copy this.
 *
 *   controller MODEL [SECONDS]
 *
 * Reads (here: synthesises) one ReSkin reading every 2.5 ms on an absolute
 * deadline (clock_nanosleep TIMER_ABSTIME, so lateness never accumulates),
 * pushes it into the engine, decides over the last 160 predictions (plies_vote_*:
 * the mode, as the reference policy, and the mean log-probability) and
 * counts deadline misses. It asks for SCHED_FIFO and locked memory first
 * (without them a busy machine delays wake-ups by milliseconds; it runs on
 * regardless). A real controller replaces read_sensor() with its
 * serial read and act() with its gripper command.
 */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sched.h>
#include <sys/mman.h>
#include <time.h>

#include "infer/plies_infer.h"

#define RATE_HZ 400
#define VOTE_M 160

static void read_sensor(float* r, int C, long t) {
  for (int c = 0; c < C; ++c) r[c] = 1000.0f + 40.0f * (float)sin(0.02 * (double)t + c) + (float)(c * 10);
}

static long long ns_of(const struct timespec* ts) { return (long long)ts->tv_sec * 1000000000LL + ts->tv_nsec; }

int main(int argc, char** argv) {
  if (argc < 2) {
    fprintf(stderr, "usage: controller MODEL [SECONDS]\n");
    return 2;
  }
  char* end = NULL;
  const double seconds = argc > 2 ? strtod(argv[2], &end) : 2.0;
  if (argc > 2 && (end == argv[2] || *end != '\0' || !(seconds > 0 && seconds <= 86400))) {
    fprintf(stderr, "controller: SECONDS: '%s' is not a number of seconds in (0, 86400]\n", argv[2]);
    return 2;
  }
  plies_engine* e = plies_open(argv[1]);
  if (!e) {
    fprintf(stderr, "controller: %s\n", plies_last_error());
    return 1;
  }
  const int C = plies_channels(e), K = plies_classes(e);
  float reading[256], proba[PLIES_MAX_CLASSES];
  int misses = 0;
  long long worst_ns = 0;
  if (C > 256) {
    fprintf(stderr, "controller: %d channels, this example holds 256\n", C);
    plies_close(e);
    return 1;
  }
  plies_vote* vote = plies_vote_new(VOTE_M, K); /* allocates here, never in the loop */
  if (!vote) {
    fprintf(stderr, "controller: %s\n", plies_last_error());
    plies_close(e);
    return 1;
  }
  struct sched_param sp;
  memset(&sp, 0, sizeof sp);
  sp.sched_priority = 80;
  if (sched_setscheduler(0, SCHED_FIFO, &sp) != 0)
    fprintf(stderr, "controller: no SCHED_FIFO (not privileged?): running without\n");
  if (mlockall(MCL_CURRENT | MCL_FUTURE) != 0)
    fprintf(stderr, "controller: no mlockall (not privileged, or RLIMIT_MEMLOCK?): running without\n");
  printf("model %s: %d channels, %d classes, window %d\n", plies_kind(e), C, K, plies_window(e));
  /* The order read_sensor must deliver: a driver that swaps two chips' axes gets confident nonsense. */
  printf("channels %s .. %s\n", plies_channel_name(e, 0), plies_channel_name(e, C - 1));

  const long period_ns = 1000000000L / RATE_HZ, ticks = (long)(seconds * RATE_HZ);
  struct timespec next, now;
  clock_gettime(CLOCK_MONOTONIC, &next);
  plies_reset(e); /* grasp onset */
  plies_vote_reset(vote);
  for (long t = 0; t < ticks; ++t) {
    next.tv_nsec += period_ns;
    if (next.tv_nsec >= 1000000000L) {
      next.tv_nsec -= 1000000000L;
      next.tv_sec += 1;
    }
    read_sensor(reading, C, t);
    const int k = plies_push(e, reading, C, proba, PLIES_MAX_CLASSES);
    if (k >= 0) {
      plies_vote_add(vote, k, proba, K);
    } else if (k == PLIES_BAD_WIDTH) {
      fprintf(stderr, "controller: reading of the wrong width\n");
    }
    clock_gettime(CLOCK_MONOTONIC, &now);
    const long long late = ns_of(&now) - ns_of(&next);
    if (late > 0) ++misses; /* the work overran this period's deadline */
    if (late + period_ns > worst_ns) worst_ns = late + period_ns;
    clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &next, NULL);
  }
  const int mode = plies_vote_decide(vote, PLIES_RULE_MODE), lp = plies_vote_decide(vote, PLIES_RULE_LOG_PROBA);
  printf("%ld readings, %d deadline misses, worst response %.1f us of the %ld us period; over the last %d "
         "predictions: mode %s, log-proba %s\n",
         ticks, misses, (double)worst_ns / 1e3, period_ns / 1000, VOTE_M, mode >= 0 ? plies_class_name(e, mode) : "(none)",
         lp >= 0 ? plies_class_name(e, lp) : "(none)");
  plies_vote_free(vote);
  plies_close(e);
  return 0;
}
