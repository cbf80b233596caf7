/* Version and status strings of libfm. */
#include "fm.h"

#define FM_STR2_(x) #x
#define FM_STR_(x) FM_STR2_(x)

const char *fm_version(void)
{
    return FM_STR_(FM_VERSION_MAJOR) "." FM_STR_(FM_VERSION_MINOR) "." FM_STR_(FM_VERSION_PATCH);
}

unsigned fm_version_number(void)
{
    return FM_VERSION_NUMBER;
}

const char *fm_strerror(int status)
{
    switch (status) {
#define FM_STATUS_MSG_(name, value, msg) case value: return msg;
        FM_STATUS_LIST(FM_STATUS_MSG_)
#undef FM_STATUS_MSG_
    default:
        return "unknown error";
    }
}

const char *fm_status_name(int status)
{
    switch (status) {
#define FM_STATUS_NAME_(name, value, msg) case value: return #name;
        FM_STATUS_LIST(FM_STATUS_NAME_)
#undef FM_STATUS_NAME_
    default:
        return "FM_E_UNKNOWN";
    }
}

fm_status fm_image_check(const fm_image *image)
{
    if (!image || !image->data)
        return FM_E_IMAGE;
    if (image->width < 1 || image->height < 1 || image->pixel_step < 1)
        return FM_E_IMAGE;
    /* Keep every byte offset representable: width * step and height * stride. */
    if (image->width > 32767 || image->height > 32767 || image->pixel_step > 16)
        return FM_E_IMAGE;
    if (image->stride < (ptrdiff_t)(image->width - 1) * image->pixel_step + 1)
        return FM_E_IMAGE;
    return FM_OK;
}
