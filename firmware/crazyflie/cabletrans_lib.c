/* The controller library (firmware/src), compiled as one unit inside the Crazyflie build so
   the Kbuild file needs no paths outside this folder. The same sources build the host library
   and the Python bindings, and cross-compile in firmware/Makefile's `arm` target. */
#include "../src/controller.c"
#include "../src/allocation.c"
#include "../src/wrench.c"
#include "../src/qp.c"
