/* squeal native FMU, the field reader: exactly what squeal_model.io.parse_field reads (.npy or CSV), with the
 * core's messages, then the checks of squeal_model.fields.validate_field (field.c). */
#ifndef SQUEAL_FIELD_H
#define SQUEAL_FIELD_H

#include <stddef.h>

#include "model.h"

/* parse_field of the core on the bytes of a .npy file or a CSV text named name (in messages), then
 * validate_field's value checks: SQ_OK and a malloc'ed (nz, nx) row-major field in *out (the caller frees
 * it), or the SQ_ code and the message in msg[SQ_MSG] (*out NULL). */
int sq_parse_field(const unsigned char *data, size_t size, const sq_params *p, double **out, const char *name,
                   char *msg);
/* sq_parse_field on the contents of the file at path. */
int sq_read_field_file(const char *path, const sq_params *p, double **out, char *msg);

#endif
