/*
 * fuzz.h - what the fuzz targets (fuzz/fuzz_*.c) share.
 *
 * Every target defines LLVMFuzzerTestOneInput. It links either with
 * libFuzzer (make fuzz: clang -fsanitize=fuzzer,address,undefined) or with
 * fuzz/replay.c, a main() that feeds it the files of a corpus (make check
 * runs each over fixtures/fuzz/<target>/). A target checks the contract of
 * the code it drives (the documented statuses, the invariants of what comes
 * out) and calls fuzz_fail on a violation, which aborts: libFuzzer then saves
 * the input, and the replay fails make check.
 *
 * The parsers under test read paths, so the targets write the input to a
 * scratch folder of their own (fuzz_dir: $TMPDIR or /tmp, made once per
 * process and removed at exit).
 */
#ifndef FM_FUZZ_H
#define FM_FUZZ_H

#include <stddef.h>
#include <stdint.h>

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

/* Print "fuzz: <message>" to stderr and abort(). */
void fuzz_fail(const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 1, 2), noreturn))
#endif
    ;

/* What the input did ("fmf_face_read: FM_E_MODEL_CORRUPT ..."), printed
 * to stderr only when fuzz_verbose is set (replay -v): to see which paths a
 * corpus reaches. */
extern int fuzz_verbose;
void fuzz_note(const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 1, 2)))
#endif
    ;

/* A malloc'd copy of the input (never NULL: fuzz_fail when out of memory)
 * with its own size written little-endian into size_bytes (4 or 8) bytes at
 * size_at and the CRC-32 (zlib's) of all but its last 4 bytes into those,
 * when it has at least min bytes: the envelope of model.bin and .fmf, so that
 * mutations get past the checksum to the parser. */
uint8_t *fuzz_fixed_copy(const uint8_t *data, size_t size, size_t size_at, int size_bytes,
                         size_t min);

/* The process's scratch folder (created on first use; fuzz_fail when it
 * cannot be). Its files are removed, and it, at exit. */
const char *fuzz_dir(void);

/* fuzz_dir()/name into path (cap bytes); fuzz_fail when it does not fit. */
void fuzz_path(char *path, size_t cap, const char *name);

/* Write size bytes to fuzz_dir()/name (replacing it); the full path into
 * path (cap bytes). fuzz_fail on an I/O error: that is the harness's
 * problem, never a finding. */
void fuzz_write(const char *name, const uint8_t *data, size_t size, char *path, size_t cap);

/* Remove every file in fuzz_dir() (not the folder). */
void fuzz_clear(void);

/* err must name what failed: a message that does not contain what (e.g.
 * the path) is a contract violation of the fmio/fmf readers. */
void fuzz_check_err(const char *err, const char *what);

#endif /* FM_FUZZ_H */
