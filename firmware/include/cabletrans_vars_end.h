/* Ends one expansion of cabletrans_vars.def: undefines every entry macro, so the next
   expansion can define its own. Deliberately without an include guard. */
#undef CT_PARAM
#undef CT_PARAM_STOCK
#undef CT_PARAM_GLUE
#undef CT_LOG
#undef CT_LOG_GLUE
#undef CT_LOG_STOCK
#undef CT_LOG_SITL
