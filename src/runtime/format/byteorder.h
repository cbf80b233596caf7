/*
 * byteorder.h - little-endian encoding of the project's binary files, the
 * one set of helpers for model.bin (written by src/trainer/model_write.c,
 * read by src/runtime/format/model_read.c) and the face model .fmf
 * (src/face/fmf_io.c): both formats are little-endian whatever
 * the host, so values go through bytes, never through a cast of the buffer.
 * Header-only (static inline), internal to the project.
 */
#ifndef FM_BYTEORDER_H
#define FM_BYTEORDER_H

#include <stdint.h>
#include <string.h>

static inline void fm__put_le16(uint8_t *p, uint16_t v)
{
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
}

static inline void fm__put_le32(uint8_t *p, uint32_t v)
{
    for (int i = 0; i < 4; i++)
        p[i] = (uint8_t)(v >> (8 * i));
}

static inline void fm__put_le64(uint8_t *p, uint64_t v)
{
    for (int i = 0; i < 8; i++)
        p[i] = (uint8_t)(v >> (8 * i));
}

static inline uint16_t fm__get_le16(const uint8_t *p)
{
    return (uint16_t)(p[0] | (p[1] << 8));
}

static inline uint32_t fm__get_le32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}

static inline uint64_t fm__get_le64(const uint8_t *p)
{
    return (uint64_t)fm__get_le32(p) | ((uint64_t)fm__get_le32(p + 4) << 32);
}

/* The IEEE-754 bits of a float and back (memcpy: no aliasing, no conversion). */
static inline uint32_t fm__f32_bits(float f)
{
    uint32_t u;
    memcpy(&u, &f, 4);
    return u;
}

static inline float fm__bits_f32(uint32_t u)
{
    float f;
    memcpy(&f, &u, 4);
    return f;
}

#endif /* FM_BYTEORDER_H */
