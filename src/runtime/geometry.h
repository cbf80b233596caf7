/*
 * geometry.h - the geometry core shared by the runtime and the trainer:
 * quaternions, rigid transforms, pinhole projection (paper Eq. 2) and
 * blendshape evaluation at landmark points (Eq. 5 and 8).
 *
 * Internal to libfm (not installed); the trainer and tools include it through
 * -Isrc/runtime. Conventions are those of fm.h: quaternions (w, x, y, z),
 * active rotation model->camera, OpenGL camera looking down -Z, image
 * coordinates with (0, 0) at the centre of the top-left pixel.
 * Everything is float: this is per-frame pose work on a few hundred points,
 * not the pixel hot path (which is integer, in the kernels).
 */
#ifndef FM_GEOMETRY_H
#define FM_GEOMETRY_H

/* out = a * b (apply b first, then a). out may alias a or b. */
void fm__quat_mul(const float a[4], const float b[4], float out[4]);
/* The inverse of a unit quaternion (its conjugate). out may alias q. */
void fm__quat_conj(const float q[4], float out[4]);
/* Scale q to unit norm, with w >= 0 (q and -q are the same rotation).
 * A zero quaternion becomes the identity. Returns the norm before. */
float fm__quat_normalize(float q[4]);
/* Rotation of angle_rad about the (not necessarily unit) axis. A zero axis
 * gives the identity. */
void fm__quat_from_axis_angle(const float axis[3], float angle_rad, float out[4]);
/* The rotation angle of q in radians, in [0, pi]. */
float fm__quat_angle(const float q[4]);
/* Row-major 3x3 rotation matrix of a unit quaternion. */
void fm__quat_to_mat(const float q[4], float m[9]);
/* The unit quaternion (w >= 0) of a rotation matrix (Shepperd's method). */
void fm__mat_to_quat(const float m[9], float q[4]);
/* out = R(q) * p. out may alias p. */
void fm__quat_rotate(const float q[4], const float p[3], float out[3]);

/* Rigid transform p -> R p + T, R as a unit quaternion. */
typedef struct fm__rigid {
    float rot[4];
    float trans[3];
} fm__rigid;

/* out = R(x) p + T. out may alias p. */
void fm__rigid_apply(const fm__rigid *x, const float p[3], float out[3]);
/* out = a o b, i.e. out(p) = a(b(p)). out may alias a or b. */
void fm__rigid_compose(const fm__rigid *a, const fm__rigid *b, fm__rigid *out);
/* out = x^-1. out may alias x. */
void fm__rigid_invert(const fm__rigid *x, fm__rigid *out);

/* Pinhole camera of Eq. 2: focal length in pixels, principal point at the
 * image centre. */
typedef struct fm__camera {
    float focal;
    float cx, cy;
} fm__camera;

/* The camera of a width x height image: cx = (width - 1) / 2, cy likewise. */
void fm__camera_init(fm__camera *cam, float focal, int width, int height);
/* Project camera-space p to pixels. Returns 1 when p is in front of the
 * camera (Z < -1e-6), else 0 and leaves uv unchanged. */
int fm__project(const fm__camera *cam, const float p[3], float uv[2]);

/*
 * Blendshapes at landmark points (Eq. 5): out = B0 + sum_j coef[j] * D_j, where
 * b0 holds n_points xyz triples and deltas holds n_expr consecutive blocks of
 * n_points xyz triples (D_j = B_j - B0). out must not alias the inputs.
 */
/* The face size: the largest axis extent of n >= 1 points (xyz triples),
 * e.g. the neutral landmarks (about 14 cm for an adult). */
float fm__face_size(const float *pts, int n);

void fm__blend_points(const float *b0, const float *deltas, int n_expr, int n_points,
                      const float *coef, float *out);
/* Eq. 8, the reconstruction RC(x): rotate the blended points by R, without
 * translation. out must not alias the inputs. */
void fm__reconstruct_rotated(const float *b0, const float *deltas, int n_expr, int n_points,
                             const float *coef, const float rot[4], float *out);

#endif /* FM_GEOMETRY_H */
