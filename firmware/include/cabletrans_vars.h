/*
 * The parameter and log-variable table (cabletrans_vars.def) as the C side sees it.
 *
 * On the Crazyflie the integration code expands the same list into PARAM_ADD / LOG_ADD lines
 * of the stock param and log frameworks; on the host, src/vars.c expands it into the
 * descriptor table below (the SITL's tests compare it with what cabletrans_cli/sitl/vars.py
 * reads from the file). src/vars.c also checks, at compile time, that every name fits a TOC
 * packet and that every type matches the size of its C field.
 */
#ifndef CABLETRANS_VARS_H
#define CABLETRANS_VARS_H

#include "cabletrans.h"

#ifdef __cplusplus
extern "C" {
#endif

#define CT_VAR_NAME_MAX 24 /* group + name, characters */

enum ct_var_type {
  CT_TYPE_UINT8 = 0, CT_TYPE_UINT16 = 1, CT_TYPE_UINT32 = 2,
  CT_TYPE_INT8 = 3, CT_TYPE_INT16 = 4, CT_TYPE_INT32 = 5, CT_TYPE_FLOAT = 6
};

/* where a variable lives */
enum ct_var_home {
  CT_HOME_PARAMS = 0, /* a ct_params field */
  CT_HOME_INPUT = 1,  /* a ct_input field */
  CT_HOME_OUTPUT = 2, /* a ct_output field */
  CT_HOME_GLUE = 3,   /* the code that runs the library on board */
  CT_HOME_STOCK = 4,  /* the stock Crazyflie firmware */
  CT_HOME_SITL = 5    /* only the simulated robot */
};

typedef struct {
  const char *group;
  const char *name;
  int is_param;   /* 1: parameter, 0: log variable */
  int type;       /* enum ct_var_type */
  int readonly;
  int home;       /* enum ct_var_home */
  int offset;     /* bytes into the home struct; -1 outside the library's structs */
  float value, min, max; /* parameters: default and limits */
} ct_var_info;

/* Entries in table order: the parameters first, then the log variables. */
int ct_var_count(void);
const ct_var_info *ct_var_at(int i);

#ifdef __cplusplus
}
#endif
#endif
