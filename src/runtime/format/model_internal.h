/*
 * model_internal.h - the loaded model as native, aligned arrays inside the
 * caller's memory (built once by format/model_read.c after validating
 * everything, so the tracker's hot loop runs without checks). Internal.
 */
#ifndef FM_MODEL_INTERNAL_H
#define FM_MODEL_INTERNAL_H

#include <stddef.h>
#include <stdint.h>

#include "fm.h"

#define FM__SEARCH_LANDMARKS 16 /* landmark subset of the augmented-shape search */

typedef struct fm__stage {
    int n_points;
    int n_ferns;
    const uint16_t *point_lm;  /* n_points landmark indices, < n_landmarks */
    const float *point_off;    /* n_points * 3, cm at the rest pose */
    /* rank 0: the bins are motion deltas, row_len = dim_pad entries per row,
     * and unit (dim_pad) is the value of one native step per dimension.
     * rank r >= 1 (flag FM_MODEL_FLAG_BASIS): the bins are r coefficients
     * in the stage's basis, row_len = r rounded up to 8 (padding 0), unit
     * (row_len) the value of one native step per coefficient, and the
     * stage's update of a vector is delta[d] = sum_j basis[j][d] c[j] with
     * c[j] the K ferns' coefficient sum (no clamp within the stage). */
    int rank, row_len;
    const float *unit;
    const float *basis;        /* rank rows of dim_pad floats (padding 0): the file's basis */
    const float *basis_n;      /* the same rows times unit[j]: per native coefficient step */
    const uint16_t *pairs;     /* n_ferns * depth * 2: a, b (< n_points) */
    const int16_t *thresh;     /* n_ferns * depth */
    /* Bin rows, n_ferns * 2^depth of dim_pad values each (padding 0):
     * bin_bits 8: int8 q, native value q << lshift[k] (lshift = 7 - file shift);
     * bin_bits 16: int16, native value as stored. One native step is unit[d]. */
    const int8_t *bins8;
    const uint8_t *lshift;     /* n_ferns (8-bit models) */
    const int16_t *bins16;
} fm__stage;

/* The native value of bin row entry i (row-major over ferns, bins, row_len)
 * of fern k, whatever the storage. For tests and the reference path. */
static inline int32_t fm__stage_bin_value(const fm__stage *s, size_t k, size_t i)
{
    return s->bins8 ? (int32_t)s->bins8[i] * (1 << s->lshift[k]) : (int32_t)s->bins16[i];
}

struct fm_model {
    int n_expr, dim, dim_pad;  /* dim = n_expr + 7; dim_pad = dim rounded up to 8 */
    int n_landmarks, n_setup, n_init;
    int depth, n_stages, bin_bits, hist_norm;
    int image_w, image_h;
    float focal;
    int max_points, max_ferns;
    size_t file_bytes, mem_bytes;
    const char (*names)[32];   /* n_expr NUL-terminated names */
    const float *b0;           /* n_landmarks * 3 */
    const float *deltas;       /* n_expr blocks of n_landmarks * 3 */
    const float *setup_x;      /* n_setup * dim, quaternions normalized */
    int nl3_pad;               /* 3 * n_landmarks rounded up to 4 */
    const float *b0_pad;       /* b0 padded to nl3_pad (zeros), 16-byte aligned */
    const float *deltas_pad;   /* n_expr blocks of nl3_pad, likewise */
    const float *setup_rc;     /* n_setup rows of nl3_pad: RC(x_s) (Eq. 8), padding 0 */
    const uint16_t *init_pairs;/* n_init * 2: expression source, rotation source (< n_setup) */
    int n_search;              /* landmarks in the search subset */
    int search_lm[FM__SEARCH_LANDMARKS];
    int search_stride;         /* n_search * 3 rounded up to 4 */
    const float *init_rc;      /* n_init rows of search_stride: RC of each initial shape on
                                  the subset, padding 0 */
    const fm__stage *stages;   /* n_stages */
    /* Optional contour landmarks (flag FM_MODEL_FLAG_CONTOUR; n_contour 0: none). */
    int n_contour, n_cand;
    int contour_rule;            /* FM_CONTOUR_OUTERMOST or FM_CONTOUR_YAW_MAP */
    const float *contour_map;    /* n_contour * 2: fractional candidate index c0 + c1 * yaw */
    const uint16_t *contour_lm;  /* n_contour landmark indices, strictly increasing */
    const int8_t *contour_side;  /* n_contour: +1 when the landmark lies at +X of the face
                                    centre (mean rest x of the landmarks), else -1 */
    const float *cand_b0;        /* n_contour * n_cand * 3 */
    const float *cand_deltas;    /* n_expr blocks of n_contour * n_cand * 3 */
    /* Optional face verifier (flag FM_MODEL_FLAG_VERIFY; verify_ferns 0: none):
     * its sample points as a stage without ferns, then verify_ferns ferns of
     * verify_depth features over those samples (hist-normalized when
     * hist_norm), each selecting one of 2^depth int16 scores; a face when
     * the sum is >= verify_threshold. One score step is verify_unit. */
    fm__stage verify_points;
    int verify_depth, verify_ferns;
    const uint16_t *verify_pairs;  /* verify_ferns * depth * 2 */
    const int16_t *verify_thresh;  /* verify_ferns * depth */
    const int16_t *verify_score;   /* verify_ferns << depth */
    float verify_unit;
    int32_t verify_threshold;
    /* Optional 2D landmark refinement (flag FM_MODEL_FLAG_REFINE2D; n_refine2d
     * 0: none; refine2d.h): n_refine2d stages like the regression's, over
     * refine2d_dim = 2 n_landmarks outputs (rows padded to refine2d_dim_pad)
     * with ferns of refine2d_depth features; each point's offset is in the
     * head frame, anchored on a 2D landmark. */
    int n_refine2d, refine2d_depth, refine2d_dim, refine2d_dim_pad;
    const fm__stage *refine2d;
    int ibug68; /* 1: header flag FM_MODEL_FLAG_IBUG68 (the landmarks are iBUG 68's) */
};

#endif /* FM_MODEL_INTERNAL_H */
