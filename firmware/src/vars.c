/* The variable table of cabletrans_vars.def, expanded for the host (see cabletrans_vars.h). */
#include <stddef.h>

#include "cabletrans_vars.h"

#define CT_SIZE_UINT8 1
#define CT_SIZE_UINT16 2
#define CT_SIZE_UINT32 4
#define CT_SIZE_INT8 1
#define CT_SIZE_INT16 2
#define CT_SIZE_INT32 4
#define CT_SIZE_FLOAT 4

#define CT_RO_RO 1
#define CT_RO_RW 0

#define CT_HOME_OF_input CT_HOME_INPUT
#define CT_HOME_OF_output CT_HOME_OUTPUT
#define CT_STRUCT_OF_input ct_input
#define CT_STRUCT_OF_output ct_output

/* Compile-time checks, C99 style: an array of negative size stops the build. The sizeof of a
   string literal counts its terminating zero, hence the 2. */
#define CT_CHECK_NAME(kind, group, name) \
  typedef char ct_name_fits_##kind##group##_##name[(sizeof(#group) + sizeof(#name) - 2 <= CT_VAR_NAME_MAX) ? 1 : -1];
#define CT_CHECK_FIELD(st, group, name, type, field) \
  typedef char ct_type_fits_##group##_##name[(sizeof(((st *)0)->field) == CT_SIZE_##type) ? 1 : -1];

#define CT_PARAM_GROUP_START(group)
#define CT_PARAM_GROUP_STOP(group)
#define CT_LOG_GROUP_START(group)
#define CT_LOG_GROUP_STOP(group)

/* A name defined twice in one kind also stops the build (a duplicate typedef). */
#define CT_PARAM(group, name, type, access, field, value, min, max, unit, meaning) \
  CT_CHECK_NAME(p_, group, name) CT_CHECK_FIELD(ct_params, p_##group, name, type, field)
#define CT_PARAM_STOCK(group, name, type, access, value, min, max, unit, meaning) CT_CHECK_NAME(p_, group, name)
#define CT_PARAM_GLUE(group, name, type, access, value, min, max, unit, meaning) CT_CHECK_NAME(p_, group, name)
#define CT_LOG(group, name, type, st, field, unit, meaning) \
  CT_CHECK_NAME(l_, group, name) CT_CHECK_FIELD(CT_STRUCT_OF_##st, l_##group, name, type, field)
#define CT_LOG_GLUE(group, name, type, unit, meaning) CT_CHECK_NAME(l_, group, name)
#define CT_LOG_STOCK(group, name, type, unit, meaning) CT_CHECK_NAME(l_, group, name)
#define CT_LOG_SITL(group, name, type, unit, meaning) CT_CHECK_NAME(l_, group, name)
#include "cabletrans_vars.def"
#include "cabletrans_vars_end.h"

#define CT_ENTRY(group, name, is_param, type, ro, home, offset, value, min, max) \
  {#group, #name, is_param, CT_TYPE_##type, ro, home, offset, (float)(value), (float)(min), (float)(max)},

/* Two passes over the list, so that parameters come first wherever the lines stand. */
static const ct_var_info table[] = {
#define CT_PARAM(group, name, type, access, field, value, min, max, unit, meaning) \
  CT_ENTRY(group, name, 1, type, CT_RO_##access, CT_HOME_PARAMS, (int)offsetof(ct_params, field), value, min, max)
#define CT_PARAM_STOCK(group, name, type, access, value, min, max, unit, meaning) \
  CT_ENTRY(group, name, 1, type, CT_RO_##access, CT_HOME_STOCK, -1, value, min, max)
#define CT_PARAM_GLUE(group, name, type, access, value, min, max, unit, meaning) \
  CT_ENTRY(group, name, 1, type, CT_RO_##access, CT_HOME_GLUE, -1, value, min, max)
#define CT_LOG(group, name, type, st, field, unit, meaning)
#define CT_LOG_GLUE(group, name, type, unit, meaning)
#define CT_LOG_STOCK(group, name, type, unit, meaning)
#define CT_LOG_SITL(group, name, type, unit, meaning)
#include "cabletrans_vars.def"
#include "cabletrans_vars_end.h"
#define CT_PARAM(group, name, type, access, field, value, min, max, unit, meaning)
#define CT_PARAM_STOCK(group, name, type, access, value, min, max, unit, meaning)
#define CT_PARAM_GLUE(group, name, type, access, value, min, max, unit, meaning)
#define CT_LOG(group, name, type, st, field, unit, meaning) \
  CT_ENTRY(group, name, 0, type, 1, CT_HOME_OF_##st, (int)offsetof(CT_STRUCT_OF_##st, field), 0, 0, 0)
#define CT_LOG_GLUE(group, name, type, unit, meaning) CT_ENTRY(group, name, 0, type, 1, CT_HOME_GLUE, -1, 0, 0, 0)
#define CT_LOG_STOCK(group, name, type, unit, meaning) CT_ENTRY(group, name, 0, type, 1, CT_HOME_STOCK, -1, 0, 0, 0)
#define CT_LOG_SITL(group, name, type, unit, meaning) CT_ENTRY(group, name, 0, type, 1, CT_HOME_SITL, -1, 0, 0, 0)
#include "cabletrans_vars.def"
};

int ct_var_count(void) { return (int)(sizeof(table) / sizeof(table[0])); }

const ct_var_info *ct_var_at(int i) { return (i >= 0 && i < ct_var_count()) ? &table[i] : NULL; }
