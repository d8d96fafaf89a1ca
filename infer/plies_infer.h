/* plies_infer.h: the C API of the plies real-time inference engine.
 *
 * For controllers written in C, or reached through an FFI (Python ctypes,
 * Rust, Julia...). Link libplies_infer (C++ inside; link with a C++ linker or
 * add -lstdc++ -lm -lpthread), or open the shared libplies_infer_c.so, which
 * exports these functions alone (an FFI; tests/install/ffi_check.py).
 *
 *   plies_engine* e = plies_open("cnn_lstm.plies");
 *   if (!e) { fprintf(stderr, "%s\n", plies_last_error()); return 1; }
 *   int C = plies_channels(e), K = plies_classes(e);  // names: plies_channel_name, plies_class_name
 *   float proba[PLIES_MAX_CLASSES];
 *   plies_reset(e);                                   // at grasp onset
 *   for (;;) {                                        // every reading, 400 Hz
 *     int k = plies_push(e, reading, C, proba, K);    // class, or < 0
 *     if (k >= 0) act_on(k, proba);
 *   }
 *   plies_close(e);
 *
 * The episode decision over the last M predictions (the grasp policy's vote):
 *
 *   plies_vote* v = plies_vote_new(160, K);          // allocates here only
 *   plies_vote_reset(v);                              // at grasp onset, with plies_reset
 *   int k = plies_push(e, reading, C, proba, K);
 *   if (k >= 0) plies_vote_add(v, k, proba, K);
 *   int decided = plies_vote_decide(v, PLIES_RULE_LOG_PROBA);   // -1 while empty
 *   plies_vote_free(v);
 *
 * Full example: infer/examples/controller.c.
 *
 * Return codes of plies_push:
 *   >= 0                  the predicted class (0 .. K-1); proba[0..K) filled
 *   PLIES_INVALID (-1)    the reading holds NaN or Inf, or a value beyond 1e6
 *                         standard deviations of the training data (a garbled
 *                         frame): no prediction, state untouched, proba[0..K) NaN
 *   PLIES_BAD_WIDTH (-2)  n != plies_channels(e): refused, state untouched, proba[0..K) NaN
 *   PLIES_BAD_ARG (-3)    e or reading is NULL, or proba_cap < K with proba non-NULL:
 *                         nothing written (checked before the width: a call wrong
 *                         in both returns -3)
 * plies_push sets no error text (it must not allocate): its return code is the error.
 *
 * Timing: plies_open allocates every buffer; plies_reset and plies_push never
 * allocate, lock or block, so they are safe in a real-time loop.
 *
 * Threads:
 *   - one engine serves one thread at a time (push/reset mutate its state);
 *     use one engine per thread, never the same engine from two threads at once;
 *   - plies_open_shared(e) makes a second engine that shares e's read-only
 *     deep weights (its own state): open the model once, give each thread its own
 *     engine. Close every engine; the weights go with the last one. Classical
 *     models (knn, svm, ...) give each engine its own predictor copy;
 *   - plies_last_error() is per thread (see its comment for which calls set it).
 */
#ifndef PLIES_INFER_H
#define PLIES_INFER_H

#ifdef __cplusplus
extern "C" {
#endif

#define PLIES_MAX_CLASSES 32
#define PLIES_INVALID (-1)
#define PLIES_BAD_WIDTH (-2)
#define PLIES_BAD_ARG (-3)

/* Episode decision rules (infer/vote.hpp): */
#define PLIES_RULE_MODE 0       /* most frequent label (ties: smallest class) */
#define PLIES_RULE_LOG_PROBA 1  /* highest mean log-probability (the default of evaluate, cv, predict) */
#define PLIES_RULE_MEAN_PROBA 2 /* highest mean probability */
#define PLIES_RULE_LAST 3       /* the newest prediction */

typedef struct plies_engine plies_engine;
typedef struct plies_vote plies_vote;

/* Loads a native model file (deep or classical). NULL on failure: see
 * plies_last_error(). precision: "fp32" (NULL means fp32), "bf16" or "int8"
 * weights for deep models (int8 also quantises each layer's inputs, W8A8:
 * docs/engine.md); a classical model takes "fp32" or NULL only. */
plies_engine* plies_open(const char* path);
plies_engine* plies_open_precision(const char* path, const char* precision);
/* plies_open_precision with EngineOptions::classical_proba: 0 makes a
 * classical model give the label alone, with one-hot probabilities (a kNN
 * then runs one search a reading, not two: about half the latency). Deep
 * models ignore it. */
plies_engine* plies_open_options(const char* path, const char* precision, int classical_proba);
/* A new engine over the same loaded weights, with its own (reset) state. */
plies_engine* plies_open_shared(const plies_engine* e);
void plies_close(plies_engine* e); /* NULL is fine */

/* A NULL e gives 0 (counts) or NULL (names). Every name is the engine's own:
 * valid until plies_close(e). */
int plies_channels(const plies_engine* e);            /* C: floats per reading */
int plies_classes(const plies_engine* e);             /* K */
const char* plies_class_name(const plies_engine* e, int k); /* NULL if out of range */
/* Channel c's name, in the order plies_push reads a reading's values ("m0_x",
 * ...): check a sensor driver's order against it at start-up. NULL if out of range. */
const char* plies_channel_name(const plies_engine* e, int c);
const char* plies_kind(const plies_engine* e);        /* "cnn-lstm", "knn", ... */
int plies_window(const plies_engine* e);              /* bilstm's trailing window, 0 for streaming models */

void plies_reset(plies_engine* e);
/* reading: n raw floats; proba: NULL or room for proba_cap >= K floats. */
int plies_push(plies_engine* e, const float* reading, int n, float* proba, int proba_cap);

/* A vote over the last `window` predictions of `classes` classes. NULL on
 * failure (window < 1 or > 2^24, classes < 1 or > PLIES_MAX_CLASSES): see
 * plies_last_error(). */
plies_vote* plies_vote_new(int window, int classes);
void plies_vote_free(plies_vote* v); /* NULL is fine */
void plies_vote_reset(plies_vote* v);
/* Adds one prediction (label and proba[0..n), n = classes); returns 1 if
 * counted, 0 if skipped (label out of range, NULL, n != classes, or a
 * probability that is negative, NaN or Inf). Never allocates. It takes proba
 * as given (not checked to sum to 1, nor to agree with label): pass what
 * plies_push wrote. */
int plies_vote_add(plies_vote* v, int label, const float* proba, int n);
/* The decision under rule (PLIES_RULE_*): a class, or -1 while empty or for an unknown rule. */
int plies_vote_decide(const plies_vote* v, int rule);
/* "mode", "log-proba", "mean-proba", "last" -> PLIES_RULE_*; -1 if unknown or NULL. */
int plies_rule_from_name(const char* name);

/* The message of this thread's last failed plies_open, plies_open_precision,
 * plies_open_options, plies_open_shared or plies_vote_new ("" if the last of those calls
 * succeeded). Other calls neither set nor clear it. The pointer is valid until
 * the next of those calls on this thread: copy the text to keep it. */
const char* plies_last_error(void);

/* The library's version, "MAJOR.MINOR.PATCH" (the project's; `plies --version`
 * prints the CLI's): before 1.0 a minor release may change the API. */
const char* plies_version(void);

#ifdef __cplusplus
}
#endif

#endif /* PLIES_INFER_H */
