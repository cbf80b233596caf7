/*
 * lapack.h - the LAPACK routines the trainer calls, declared once (LAPACK
 * ships no C header of its Fortran symbols; LAPACKE is another package).
 * Fortran conventions: every argument by pointer, matrices column-major. A
 * row-major symmetric matrix is its own transpose, so the row-major lower
 * triangle the trainer fills is LAPACK's column-major "U" triangle. The
 * hidden lengths of the one-character string arguments are left out, as
 * every C caller of the reference LAPACK does.
 */
#ifndef FM_TRAINER_LAPACK_H
#define FM_TRAINER_LAPACK_H

/* Solves A X = B for SPD A (n x n): A is overwritten by its Cholesky factor,
 * B (n x nrhs) by X. info: 0, or k > 0 when A is not positive definite. */
void dposv_(const char *uplo, const int *n, const int *nrhs, double *a, const int *lda, double *b,
            const int *ldb, int *info);
/* The Cholesky factor of SPD A in place (info as dposv_). */
void dpotrf_(const char *uplo, const int *n, double *a, const int *lda, int *info);
/* Solves A X = B with the factor of dpotrf_ (same uplo). */
void dpotrs_(const char *uplo, const int *n, const int *nrhs, const double *a, const int *lda, double *b,
             const int *ldb, int *info);

/* Eigenvalues (ascending, into w) and, with jobz "V", the orthonormal
 * eigenvectors (the columns of a) of symmetric A (n x n). lwork >= 3n - 1. */
void dsyev_(const char *jobz, const char *uplo, const int *n, double *a, const int *lda, double *w,
            double *work, const int *lwork, int *info);

#endif /* FM_TRAINER_LAPACK_H */
