/*
 * procedural.h - the face model libfm makes itself (`fmface synth`): a
 * procedural head with real geometry, a few identity modes, ARKit-named
 * expression blendshapes, a procedural texture and a 68-point landmark map
 * in iBUG order. Tests and `make demo` use it, so they never need ../shared.
 */
#ifndef FM_PROCEDURAL_H
#define FM_PROCEDURAL_H

#include <stddef.h>
#include <stdint.h>

#include "face.h"

/* Build the procedural head into *out (which must be empty: fmf_face_init).
 * The same seed gives the same model, bit for bit. On error *out is left
 * empty and err holds a message. */
fm_status fmf_face_synth(fmf_face *out, uint32_t seed, char *err, size_t err_size);

#endif /* FM_PROCEDURAL_H */
