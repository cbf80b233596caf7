/* regress_rng.c - the trainer's random streams (splitmix64) and small shared
 * helpers. A stream is named by (seed, purpose, index), so no random state is
 * ever shared between threads and the model does not depend on the thread
 * count. */
#include <math.h>

#include "runtime/geometry.h"
#include "train.h"

static uint64_t mix64(uint64_t z)
{
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
}

void fmt__rng_seed(fmt__rng *r, uint64_t seed, uint64_t purpose, uint64_t index)
{
    r->s = mix64(mix64(mix64(seed + 0x9e3779b97f4a7c15ULL) ^ purpose) + index);
}

uint64_t fmt__rng_u64(fmt__rng *r)
{
    r->s += 0x9e3779b97f4a7c15ULL;
    return mix64(r->s);
}

double fmt__rng_uniform(fmt__rng *r)
{
    return (double)(fmt__rng_u64(r) >> 11) * (1.0 / 9007199254740992.0);
}

double fmt__rng_normal_of(uint64_t a, uint64_t b)
{
    /* Box-Muller; 1 - u is in (0, 1], so the log is finite. */
    double u = 1.0 - (double)(a >> 11) * (1.0 / 9007199254740992.0);
    double v = (double)(b >> 11) * (1.0 / 9007199254740992.0);
    return sqrt(-2.0 * log(u)) * cos(6.283185307179586 * v);
}

double fmt__rng_normal(fmt__rng *r)
{
    const uint64_t a = fmt__rng_u64(r);
    return fmt__rng_normal_of(a, fmt__rng_u64(r));
}

uint8_t fmt__round_gray(double x)
{
    if (!(x >= 0.5))
        return 0;
    if (x >= 255.5)
        return 255;
    const int t = (int)x;
    return (uint8_t)(t + (x - (double)t >= 0.5));
}

int fmt__rng_int(fmt__rng *r, int n)
{
    return (int)(fmt__rng_uniform(r) * (double)n);
}


void fmt__apply_delta(float *x, const float *d, int n_expr)
{
    const int dim = fmt_dim(n_expr);
    for (int j = 0; j < dim; j++)
        x[j] += d[j];
    for (int j = 0; j < n_expr; j++)
        x[j] = x[j] < 0.0f ? 0.0f : (x[j] > 1.0f ? 1.0f : x[j]);
}
