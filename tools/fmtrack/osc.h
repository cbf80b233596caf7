/*
 * osc.h - Open Sound Control 1.0 encoding, a UDP sender, and the VMC
 * (Virtual Motion Capture) protocol messages fmtrack sends each frame.
 *
 * OSC 1.0 (opensoundcontrol.org/spec-1_0):
 *  - a message is an address string, a type-tag string starting with ',',
 *    then the arguments; strings are NUL-terminated and zero-padded to a
 *    multiple of 4 bytes; int32 ('i') and float32 ('f') are big-endian.
 *  - a bundle is the string "#bundle", an 8-byte NTP time tag (big-endian;
 *    the value 1 means "immediately"), then elements, each an int32 byte
 *    size followed by that many bytes (a message or a nested bundle).
 *
 * Everything writes into a caller-provided buffer; an overflow is sticky
 * (fmo_buf.overflow) and the encoded length then stays unusable.
 */
#ifndef FM_TRACK_OSC_H
#define FM_TRACK_OSC_H

#include <stddef.h>
#include <stdint.h>

typedef struct fmo_buf {
    uint8_t *data;
    size_t cap;
    size_t len;
    int overflow; /* 1 once anything did not fit */
} fmo_buf;

#define FMO_TIMETAG_IMMEDIATE 1ULL

void fmo_buf_init(fmo_buf *b, uint8_t *mem, size_t cap);

/* Low-level writers (big-endian, OSC padding). */
void fmo_put_int32(fmo_buf *b, int32_t v);
void fmo_put_float32(fmo_buf *b, float v);
void fmo_put_string(fmo_buf *b, const char *s);

/*
 * Append one OSC message: address, then the arguments described by types
 * (without the leading ','): 'i' int, 'f' double (sent as float32), 's'
 * const char *. Unknown type characters set overflow (an encoding error).
 */
void fmo_message(fmo_buf *b, const char *address, const char *types, ...);

/* Start a bundle at the end of b (the "#bundle" header and time tag). */
void fmo_bundle_begin(fmo_buf *b, uint64_t timetag);
/* Append one message as a bundle element (its int32 size, then the message). */
void fmo_bundle_message(fmo_buf *b, const char *address, const char *types, ...);

/* ---- UDP sender ---------------------------------------------------------- */
typedef struct fmo_sender {
    int fd;
    unsigned char addr[128]; /* struct sockaddr_storage bytes */
    unsigned addr_len;
} fmo_sender;

/* Resolve "HOST:PORT" (IPv4 name or address; "[v6]:port" too) and open a UDP
 * socket. 0 on success; -1 with a message in err. */
int fmo_sender_open(fmo_sender *s, const char *host_port, char *err, size_t err_size);
/* Send one datagram; 0 on success, -1 on error (errno set). */
int fmo_sender_send(fmo_sender *s, const void *data, size_t len);
void fmo_sender_close(fmo_sender *s);

/* ---- VMC ------------------------------------------------------------------ */
/*
 * One frame of VMC, as a bundle:
 *   /VMC/Ext/OK        i 1 (model loaded) when tracked, 0 when lost
 *   /VMC/Ext/T         f time_s
 *   /VMC/Ext/Root/Pos  s "root" f px py pz qx qy qz qw   (head translation)
 *   /VMC/Ext/Bone/Pos  s "Head" f 0 0 0 qx qy qz qw      (head rotation)
 *   /VMC/Ext/Blend/Val s name f value                    (per ARKit name)
 *   /VMC/Ext/Blend/Apply
 * When lost, only OK, T and Apply are sent (the receiver keeps its pose).
 *
 * Coordinates: VMC is Unity's left-handed frame (+X right, +Y up, +Z
 * forward; metres). libfm's face frame is right-handed with +X the
 * subject's left; the avatar's frame is the face frame mirrored in X (S =
 * diag(-1, 1, 1)), so a rotation R becomes S R S, i.e. the quaternion
 * (w, x, y, z) becomes (w, x, -y, -z) in Unity's (x, y, z, w) order: qx = x,
 * qy = -y, qz = -z, qw = w. The translation (cm, camera frame) becomes
 * Root/Pos ((-tx), ty, tz - ref_z) / 100 m with ref_z = -60 cm (the face
 * 60 cm away is the avatar's rest position). The avatar moves like the
 * unmirrored camera image: turn to your left and it turns to its left.
 */
typedef struct fmo_vmc_frame {
    int tracked;
    double time_s;
    float rot[4];   /* w, x, y, z (libfm) */
    float trans[3]; /* cm, camera frame */
    int n_blend;
    const char *const *blend_names; /* ARKit names */
    const float *blend_values;
} fmo_vmc_frame;

#define FMO_VMC_REF_Z_CM (-60.0f)

void fmo_vmc_bundle(fmo_buf *b, const fmo_vmc_frame *f);
/* The conversion above, exposed for tests: pos (x, y, z m) and quat (x, y, z, w). */
void fmo_vmc_convert(const float rot[4], const float trans[3], float pos[3], float quat[4]);

#endif /* FM_TRACK_OSC_H */
