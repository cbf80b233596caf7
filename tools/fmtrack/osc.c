/* osc.c - OSC 1.0 encoding, UDP sending and VMC frames (see osc.h). */
#include "osc.h"

#include <errno.h>
#include <netdb.h>
#include <netinet/in.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/types.h>
#include <unistd.h>

void fmo_buf_init(fmo_buf *b, uint8_t *mem, size_t cap)
{
    b->data = mem;
    b->cap = cap;
    b->len = 0;
    b->overflow = 0;
}

static int fmo_reserve(fmo_buf *b, size_t n)
{
    if (b->overflow || n > b->cap - b->len) {
        b->overflow = 1;
        return 0;
    }
    return 1;
}

static void fmo_put_u32(fmo_buf *b, uint32_t v)
{
    if (!fmo_reserve(b, 4))
        return;
    uint8_t *p = b->data + b->len;
    p[0] = (uint8_t)(v >> 24);
    p[1] = (uint8_t)(v >> 16);
    p[2] = (uint8_t)(v >> 8);
    p[3] = (uint8_t)v;
    b->len += 4;
}

void fmo_put_int32(fmo_buf *b, int32_t v) { fmo_put_u32(b, (uint32_t)v); }

void fmo_put_float32(fmo_buf *b, float v)
{
    uint32_t u;
    memcpy(&u, &v, 4);
    fmo_put_u32(b, u);
}

void fmo_put_string(fmo_buf *b, const char *s)
{
    size_t n = strlen(s);
    size_t padded = (n + 4) & ~(size_t)3; /* at least one NUL, to a multiple of 4 */
    if (!fmo_reserve(b, padded))
        return;
    memcpy(b->data + b->len, s, n);
    memset(b->data + b->len + n, 0, padded - n);
    b->len += padded;
}

static void fmo_vmessage(fmo_buf *b, const char *address, const char *types, va_list ap)
{
    char tags[64];
    size_t nt = strlen(types);
    if (nt + 2 > sizeof tags) {
        b->overflow = 1;
        return;
    }
    tags[0] = ',';
    memcpy(tags + 1, types, nt + 1);
    fmo_put_string(b, address);
    fmo_put_string(b, tags);
    for (const char *t = types; *t; t++) {
        switch (*t) {
        case 'i': fmo_put_int32(b, (int32_t)va_arg(ap, int)); break;
        case 'f': fmo_put_float32(b, (float)va_arg(ap, double)); break;
        case 's': fmo_put_string(b, va_arg(ap, const char *)); break;
        default: b->overflow = 1; return;
        }
    }
}

void fmo_message(fmo_buf *b, const char *address, const char *types, ...)
{
    va_list ap;
    va_start(ap, types);
    fmo_vmessage(b, address, types, ap);
    va_end(ap);
}

void fmo_bundle_begin(fmo_buf *b, uint64_t timetag)
{
    fmo_put_string(b, "#bundle");
    fmo_put_u32(b, (uint32_t)(timetag >> 32));
    fmo_put_u32(b, (uint32_t)timetag);
}

void fmo_bundle_message(fmo_buf *b, const char *address, const char *types, ...)
{
    size_t at = b->len;
    fmo_put_u32(b, 0); /* the size, patched below */
    va_list ap;
    va_start(ap, types);
    fmo_vmessage(b, address, types, ap);
    va_end(ap);
    if (b->overflow)
        return;
    uint32_t size = (uint32_t)(b->len - at - 4);
    uint8_t *p = b->data + at;
    p[0] = (uint8_t)(size >> 24);
    p[1] = (uint8_t)(size >> 16);
    p[2] = (uint8_t)(size >> 8);
    p[3] = (uint8_t)size;
}

/* ---- UDP ------------------------------------------------------------------ */

int fmo_sender_open(fmo_sender *s, const char *host_port, char *err, size_t err_size)
{
    char host[256];
    const char *port;
    s->fd = -1;
    s->addr_len = 0;
    if (host_port[0] == '[') { /* [v6]:port */
        const char *close = strchr(host_port, ']');
        if (!close || close[1] != ':' || (size_t)(close - host_port - 1) >= sizeof host) {
            snprintf(err, err_size, "--osc %s: expected HOST:PORT", host_port);
            return -1;
        }
        memcpy(host, host_port + 1, (size_t)(close - host_port - 1));
        host[close - host_port - 1] = 0;
        port = close + 2;
    } else {
        const char *colon = strrchr(host_port, ':');
        if (!colon || colon == host_port || (size_t)(colon - host_port) >= sizeof host) {
            snprintf(err, err_size, "--osc %s: expected HOST:PORT (e.g. 127.0.0.1:39539)",
                     host_port);
            return -1;
        }
        memcpy(host, host_port, (size_t)(colon - host_port));
        host[colon - host_port] = 0;
        port = colon + 1;
    }
    char *end;
    long pn = strtol(port, &end, 10);
    if (*port == 0 || *end != 0 || pn < 1 || pn > 65535) {
        snprintf(err, err_size, "--osc %s: bad port '%s' (1..65535)", host_port, port);
        return -1;
    }
    struct addrinfo hints, *res = NULL;
    memset(&hints, 0, sizeof hints);
    hints.ai_family = AF_UNSPEC;
    hints.ai_socktype = SOCK_DGRAM;
    int rc = getaddrinfo(host, port, &hints, &res);
    if (rc != 0 || !res) {
        snprintf(err, err_size, "--osc %s: cannot resolve '%s': %s", host_port, host,
                 gai_strerror(rc));
        return -1;
    }
    if (res->ai_addrlen > sizeof s->addr) {
        freeaddrinfo(res);
        snprintf(err, err_size, "--osc %s: address too long", host_port);
        return -1;
    }
    s->fd = socket(res->ai_family, SOCK_DGRAM, 0);
    if (s->fd < 0) {
        snprintf(err, err_size, "--osc %s: socket: %s", host_port, strerror(errno));
        freeaddrinfo(res);
        return -1;
    }
    memcpy(s->addr, res->ai_addr, res->ai_addrlen);
    s->addr_len = (unsigned)res->ai_addrlen;
    freeaddrinfo(res);
    return 0;
}

int fmo_sender_send(fmo_sender *s, const void *data, size_t len)
{
    if (s->fd < 0) {
        errno = EBADF;
        return -1;
    }
    ssize_t n = sendto(s->fd, data, len, 0, (const struct sockaddr *)(const void *)s->addr,
                       (socklen_t)s->addr_len);
    return n == (ssize_t)len ? 0 : -1;
}

void fmo_sender_close(fmo_sender *s)
{
    if (s->fd >= 0)
        close(s->fd);
    s->fd = -1;
}

/* ---- VMC ------------------------------------------------------------------ */

void fmo_vmc_convert(const float rot[4], const float trans[3], float pos[3], float quat[4])
{
    /* S R S with S = diag(-1, 1, 1): (w, x, y, z) -> (w, x, -y, -z). */
    quat[0] = rot[1];
    quat[1] = -rot[2];
    quat[2] = -rot[3];
    quat[3] = rot[0];
    pos[0] = -trans[0] / 100.0f;
    pos[1] = trans[1] / 100.0f;
    pos[2] = (trans[2] - FMO_VMC_REF_Z_CM) / 100.0f;
}

void fmo_vmc_bundle(fmo_buf *b, const fmo_vmc_frame *f)
{
    fmo_bundle_begin(b, FMO_TIMETAG_IMMEDIATE);
    fmo_bundle_message(b, "/VMC/Ext/OK", "i", f->tracked ? 1 : 0);
    fmo_bundle_message(b, "/VMC/Ext/T", "f", f->time_s);
    if (f->tracked) {
        float pos[3], q[4];
        fmo_vmc_convert(f->rot, f->trans, pos, q);
        fmo_bundle_message(b, "/VMC/Ext/Root/Pos", "sfffffff", "root", (double)pos[0],
                           (double)pos[1], (double)pos[2], 0.0, 0.0, 0.0, 1.0);
        fmo_bundle_message(b, "/VMC/Ext/Bone/Pos", "sfffffff", "Head", 0.0, 0.0, 0.0,
                           (double)q[0], (double)q[1], (double)q[2], (double)q[3]);
        for (int i = 0; i < f->n_blend; i++)
            fmo_bundle_message(b, "/VMC/Ext/Blend/Val", "sf", f->blend_names[i],
                               (double)f->blend_values[i]);
    }
    fmo_bundle_message(b, "/VMC/Ext/Blend/Apply", "");
}
