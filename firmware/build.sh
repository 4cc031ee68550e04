#!/usr/bin/env bash
# Builds the reference firmware (fingerlab_mcu/fingerlab_mcu.ino) for an
# Arduino Uno (ATmega328P, 16 MHz) with Debian's AVR toolchain and Arduino
# core, the way the Arduino IDE's recipe does (platform.txt: -Os, sections
# garbage-collected), and prints its flash and RAM use.
#
#   firmware/build.sh [OUT_DIR]        (default: target/firmware)
#
# Needs: gcc-avr, avr-libc, binutils-avr, arduino-core-avr (Debian packages;
# scripts/test.sh installs them). Writes OUT_DIR/fingerlab_mcu.{elf,hex} and
# OUT_DIR/size.txt ("flash N MAX" and "ram N MAX" lines, for tests).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
out="${1:-$here/../target/firmware}"
mkdir -p "$out/core"
out="$(cd "$out" && pwd)"

ARDUINO="${ARDUINO_AVR:-/usr/share/arduino/hardware/arduino/avr}"
core="$ARDUINO/cores/arduino"
variant="$ARDUINO/variants/standard"
for tool in avr-gcc avr-g++ avr-ar avr-objcopy avr-size; do
  command -v "$tool" >/dev/null || { echo "firmware/build.sh: $tool is missing (apt-get install gcc-avr binutils-avr avr-libc)" >&2; exit 1; }
done
[ -f "$core/Arduino.h" ] || { echo "firmware/build.sh: no Arduino core at $core (apt-get install arduino-core-avr)" >&2; exit 1; }

# The Uno (boards.txt: uno.build.*, uno.upload.maximum_size/_data_size).
mcu=atmega328p
flash_max=32256 # 32 KiB less the 512-byte bootloader
ram_max=2048
defs=(-mmcu=$mcu -DF_CPU=16000000L -DARDUINO=10807 -DARDUINO_AVR_UNO -DARDUINO_ARCH_AVR)
# Debian's avr-libc does not define DECIMAL_DIG, which the core's WString.cpp uses.
defs+=(-DDECIMAL_DIG=17)
inc=(-I"$core" -I"$variant")
cflags=(-Os -g -ffunction-sections -fdata-sections -flto -fno-fat-lto-objects)
cxxflags=("${cflags[@]}" -std=gnu++11 -fpermissive -fno-exceptions -fno-threadsafe-statics -Wno-error=narrowing)

# The core, as the IDE builds it (its own warnings are not ours: -w).
objs=()
for src in "$core"/*.c "$core"/*.cpp "$core"/*.S; do
  obj="$out/core/$(basename "$src").o"
  case "$src" in
    *.c) avr-gcc -c -w -std=gnu11 "${cflags[@]}" "${defs[@]}" "${inc[@]}" "$src" -o "$obj" ;;
    *.cpp) avr-g++ -c -w "${cxxflags[@]}" "${defs[@]}" "${inc[@]}" "$src" -o "$obj" ;;
    *.S) avr-gcc -c -x assembler-with-cpp -flto "${defs[@]}" "${inc[@]}" "$src" -o "$obj" ;;
  esac
  objs+=("$obj")
done
rm -f "$out/core.a"
avr-gcc-ar rcs "$out/core.a" "${objs[@]}" 2>/dev/null || avr-ar rcs "$out/core.a" "${objs[@]}"

# The sketch: C++ with Arduino.h, every warning an error (the host build in
# link/tests/integration/sketch.rs is as strict).
avr-g++ -c -Wall -Wextra -Werror "${cxxflags[@]}" "${defs[@]}" "${inc[@]}" -x c++ "$here/fingerlab_mcu/fingerlab_mcu.ino" -o "$out/fingerlab_mcu.o"
avr-gcc -Os -g -flto -fuse-linker-plugin -Wl,--gc-sections -mmcu=$mcu -o "$out/fingerlab_mcu.elf" "$out/fingerlab_mcu.o" "$out/core.a" -lm
avr-objcopy -O ihex -R .eeprom "$out/fingerlab_mcu.elf" "$out/fingerlab_mcu.hex"

# Flash: code and initialised data (.text + .data); RAM: .data + .bss (no stack).
read -r text data bss _ < <(avr-size -B "$out/fingerlab_mcu.elf" | tail -n 1)
flash=$((text + data))
ram=$((data + bss))
printf 'flash %d %d\nram %d %d\n' "$flash" "$flash_max" "$ram" "$ram_max" > "$out/size.txt"
awk -v f="$flash" -v fm="$flash_max" -v r="$ram" -v rm="$ram_max" 'BEGIN {
  printf "firmware (Arduino Uno, ATmega328P): flash %d of %d bytes (%.1f %%), RAM %d of %d bytes (%.1f %%) before the stack\n", f, fm, 100 * f / fm, r, rm, 100 * r / rm }'
echo "firmware: $out/fingerlab_mcu.elf, $out/fingerlab_mcu.hex"
