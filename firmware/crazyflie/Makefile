# The cabletrans controller as crazyflie-firmware's out-of-tree controller (docs/flight.md).
#   make CRAZYFLIE_BASE=/path/to/crazyflie-firmware        build cf2.bin
#   make CRAZYFLIE_BASE=... cload                           flash it over the Crazyradio
# Not built here: it needs crazyflie-firmware's sources, headers and its Kbuild system.
CRAZYFLIE_BASE ?= ../../../crazyflie-firmware

OOT_CONFIG := $(PWD)/app-config
# the library's headers, and its sources for cabletrans_lib.c
EXTRA_CFLAGS += -I$(PWD)/../include -I$(PWD)/../src

include $(CRAZYFLIE_BASE)/tools/make/oot.mk
