// A host stand-in for the Arduino core, just enough to run
// firmware/fingerlab_mcu/fingerlab_mcu.ino under link/tests/sketch.rs.
#pragma once
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <vector>

#define LED_BUILTIN 13
#define A1 15
#define OUTPUT 1
#define HIGH 1
#define LOW 0

extern uint32_t fake_ms;
extern int fake_output;
inline uint32_t millis() { return fake_ms; }
inline void pinMode(int, int) {}
inline void digitalWrite(int, int) {}
inline void analogWrite(int, int v) { fake_output = v; }
inline int analogRead(int) { return 205; }  // the monitor's 1 V: 0 kPa

struct FakeSerial {
  std::vector<uint8_t> in, out;
  void begin(long) {}
  int available() { return (int)in.size(); }
  int read() {
    int b = in.front();
    in.erase(in.begin());
    return b;
  }
  void write(const uint8_t *p, int n) { out.insert(out.end(), p, p + n); }
};
extern FakeSerial Serial;
