# cabletrans firmware: host library and Cortex-M4F (Crazyflie STM32F405) build with size report.
CFLAGS_COMMON = -std=c99 -O2 -Wall -Wextra -Wpedantic -Wshadow -Wdouble-promotion -Wconversion \
                -Wno-sign-conversion -fno-math-errno -Werror -Iinclude
SOURCES = src/controller.c src/allocation.c src/wrench.c src/qp.c src/vars.c
HOST_SOURCES = $(SOURCES) host/team.c host/mujoco_step.c host/fast_forward.c host/taut_step.c  # the simulator's side: host only, never on board
ARM_CC = arm-none-eabi-gcc
ARM_FLAGS = -mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard -ffunction-sections -fdata-sections
BUILD = build

.PHONY: all host arm size clean

all: host

host: $(BUILD)/host/libcabletrans.a

$(BUILD)/host/libcabletrans.a: $(HOST_SOURCES) include/*.h include/*.def src/*.h host/*.h
	mkdir -p $(BUILD)/host
	$(foreach s,$(HOST_SOURCES),$(CC) $(CFLAGS_COMMON) -Ihost -fPIC -c $(s) -o $(BUILD)/host/$(notdir $(s:.c=.o)) &&) true
	ar rcs $@ $(BUILD)/host/*.o

# Objects as they would link into the Crazyflie firmware (out-of-tree controller).
arm: $(SOURCES) include/*.h include/*.def src/*.h
	mkdir -p $(BUILD)/arm
	rm -f $(BUILD)/arm/*.o
	$(foreach s,$(SOURCES),$(ARM_CC) $(CFLAGS_COMMON) $(ARM_FLAGS) -c $(s) -o $(BUILD)/arm/$(notdir $(s:.c=.o)) &&) true

# One robot's controller linked as the Crazyflie holds it (static structs, libm, newlib-nano
# start-up): text + data = flash, data + bss = static RAM.
$(BUILD)/arm/footprint.elf: arm footprint/footprint.c
	$(ARM_CC) $(CFLAGS_COMMON) $(ARM_FLAGS) -specs=nano.specs -specs=nosys.specs -Wl,--gc-sections \
		footprint/footprint.c $(BUILD)/arm/*.o -lm -o $@

size: $(BUILD)/arm/footprint.elf
	arm-none-eabi-size -t $(BUILD)/arm/*.o
	arm-none-eabi-size $(BUILD)/arm/footprint.elf

clean:
	rm -rf $(BUILD)
