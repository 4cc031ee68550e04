// Runs the sketch on the host: each stdin line is "<ms> <hex bytes...>"; the
// bytes arrive at time ms, loop() runs once, and the line printed back is
// "<output counts> <hex bytes the sketch wrote>".
#include <unistd.h>
#include "Arduino.h"
uint32_t fake_ms = 0;
int fake_output = 0;
FakeSerial Serial;
#include FINGERLAB_SKETCH

int main() {
  alarm(20);  // a failed selftest() blinks forever: end it
  setup();
  char line[4096];
  while (fgets(line, sizeof line, stdin)) {
    char *p = line;
    fake_ms = (uint32_t)strtoul(p, &p, 10);
    for (;;) {
      char *e;
      unsigned long b = strtoul(p, &e, 16);
      if (e == p) break;
      Serial.in.push_back((uint8_t)b);
      p = e;
    }
    Serial.out.clear();
    loop();
    printf("%d", fake_output);
    for (uint8_t b : Serial.out) printf(" %02X", b);
    printf("\n");
    fflush(stdout);
  }
  return 0;
}
