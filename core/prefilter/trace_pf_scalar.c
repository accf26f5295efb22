/* trace_pf_scalar.c - the prefiltered traversal on the scalar path (trace_pf_body.h). */
#define TRACEW_SCALAR 1
#define TRACE_PF_FN pf_transmittance_scalar
#include "trace_pf_body.h"
