/*
 * outfile.h - the one way the tools write a file (docs/bad-inputs.md,
 * "Outputs"): every writer of libfmio (CSV, Y4M, MJPEG, PNG/PNM/JPEG, .pts,
 * setup directories) and every tool's own output go through it.
 *
 * The rules, so that a failed or interrupted run never loses data:
 *  - an output is a regular file or a name that does not exist yet, in a
 *    folder that exists and where a file can be created; a directory, a
 *    device (/dev/full, /dev/null), a pipe or a socket is refused, never
 *    replaced (rename() would replace any of them, even as root);
 *  - it is written to a unique temporary file next to it (mkstemp,
 *    "PATH.tmpXXXXXX") and renamed over PATH only by fmio_out_commit: until
 *    then an existing PATH is untouched, and fmio_out_discard (an error) or
 *    a stop signal (fmio_out_remove_on_signal) removes the temporary;
 *  - a symbolic link to a regular file is followed: its target is replaced
 *    and the link kept;
 *  - "-" is stdout when the caller allows it (FMIO_OUT_STDOUT).
 */
#ifndef FMIO_OUTFILE_H
#define FMIO_OUTFILE_H

#include <stddef.h>
#include <stdio.h>

#include "fm.h"

#define FMIO_OUT_STDOUT 1u /* "-" means stdout */

typedef struct fmio_out fmio_out;

/* Whether path may be written under the rules above, without writing it:
 * the folder is probed by creating and removing a temporary file in it.
 * FM_OK; FM_E_ARG (no path, a directory, not a regular file, a link to
 * one), FM_E_IO (the folder is missing or not writable, the file is
 * read-only, a link to nothing), with
 * "PATH: problem" in err. For tools that must know before a long run. */
fm_status fmio_out_check(const char *path, unsigned flags, char *err, size_t err_size);

/* Checks path as fmio_out_check, then opens its temporary file for writing
 * (binary; the final mode is an existing file's, else 0666 minus the
 * umask). *out is NULL on error. Errors as fmio_out_check, FM_E_NOMEM. */
fm_status fmio_out_open(const char *path, unsigned flags, fmio_out **out, char *err,
                        size_t err_size);

/* The stream to write to (stdout for "-"). */
FILE *fmio_out_file(const fmio_out *o);
/* The path as given (for messages). */
const char *fmio_out_path(const fmio_out *o);
/* 1 when the output is stdout. */
int fmio_out_is_stdout(const fmio_out *o);

/* Flushes and closes the temporary and renames it over the path (stdout:
 * flushes only); frees o (NULL: FM_OK). On a write error the temporary is
 * removed, the old file kept, and FM_E_IO returned with "PATH: write
 * error: reason" in err. */
fm_status fmio_out_commit(fmio_out *o, char *err, size_t err_size);

/* Closes and removes the temporary, leaving the path as it was; frees o
 * (NULL: nothing). stdout is only flushed. */
void fmio_out_discard(fmio_out *o);

/* Installs handlers of SIGINT, SIGTERM and SIGHUP that remove every open
 * output's temporary file, then die of the signal as before. For tools
 * without their own handling of these signals (fmtrain, fmsynth, fmface,
 * fmeval); fmtrack stops cleanly on them instead and commits. */
void fmio_out_remove_on_signal(void);

#endif /* FMIO_OUTFILE_H */
