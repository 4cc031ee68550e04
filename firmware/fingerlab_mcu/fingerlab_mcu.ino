// fingerlab_mcu: reference firmware for the fingerlab link protocol v1
// (firmware/PROTOCOL.md). It mirrors link/src/board.rs rule for rule:
// CONFIG, SETPOINT, HEARTBEAT, BEGIN in; STATUS or ERROR out, one per valid
// frame, same seq; the vent rule. Checked three ways: link/tests/sketch.rs
// compiles it for the host against a stand-in Arduino core and checks it
// answers byte for byte like the board rules (which fingerlab-mcu-sim runs);
// firmware/build.sh builds it for an Arduino Uno with Debian's AVR toolchain
// and core, and tests/tests/e2e/firmware_avr.rs runs that image in simavr against
// the server; selftest() checks the document's test vectors at power-up.
// (Helper names avoid the core's: USBAPI.h has `typedef unsigned short u16`.)
//
// Output: OUT_PIN drives the regulator's set-point input. On an 8-bit PWM pin
// put an RC filter (e.g. 10 kOhm + 10 uF) and, for the ITV0010's 0-10 V input,
// an op-amp gain of 2; a board with a DAC (Zero, Due: A0) gives a clean level.
// Pressure read-back (optional): the regulator's monitor output on PRESSURE_PIN.

#include <Arduino.h>

// ---- board settings -------------------------------------------------------
#define BAUD 115200
#define OUT_PIN 9            // PWM pin, or A0 (DAC) on a SAMD/Due board
#define OUT_RESOLUTION 8     // bits; 12 with a DAC and analogWriteResolution(12)
#define HAS_PRESSURE 1       // 0 if the monitor output is not wired
#define PRESSURE_PIN A1
#define PRESSURE_FULL_SCALE_CENTI_KPA 10000  // pressure at the monitor's 5 V
#define PRESSURE_ZERO_COUNTS 205             // the monitor's 1 V at 0 kPa (10-bit ADC, 5 V reference)
#define LED_PIN LED_BUILTIN

// ---- protocol constants (PROTOCOL.md) -------------------------------------
static const uint8_t VERSION = 1;
enum : uint8_t { T_CONFIG = 0x01, T_SETPOINT = 0x02, T_HEARTBEAT = 0x03, T_BEGIN = 0x04, T_STATUS = 0x81, T_ERROR = 0x82 };
enum : uint8_t { E_VERSION = 1, E_UNKNOWN_TYPE = 2, E_BAD_LENGTH = 3, E_NOT_CONFIGURED = 4, E_BAD_CONFIG = 5, E_OUT_OF_RANGE = 6 };
enum : uint8_t { F_CONFIGURED = 1, F_VENTED = 2, F_HAS_PRESSURE = 4, F_HAS_ANGLE = 8 };
static const uint8_t MAX_PAYLOAD = 16;
static const uint8_t MAX_PACKET = 4 + MAX_PAYLOAD + 2;
static const uint8_t MAX_CHUNK = MAX_PACKET + 1;  // COBS of the largest packet

// ---- board state (link/src/board.rs) ---------------------------------------
static bool configured = false;
static bool vented = true;
static uint16_t vent_timeout_ms = 0, full_scale = 0, output_max = 0, output_zero = 0;
static uint16_t setpoint = 0;        // 0.01 kPa
static uint32_t last_valid_ms = 0;

// ---- CRC-16/CCITT-FALSE ----------------------------------------------------
uint16_t crc16(const uint8_t *p, uint8_t n) {
  uint16_t c = 0xFFFF;
  while (n--) {
    c ^= (uint16_t)(*p++) << 8;
    for (uint8_t i = 0; i < 8; i++) c = (c & 0x8000) ? (c << 1) ^ 0x1021 : (c << 1);
  }
  return c;
}

static uint16_t get16(const uint8_t *p) { return (uint16_t)p[0] | ((uint16_t)p[1] << 8); }
static void put16(uint8_t *p, uint16_t v) { p[0] = v & 0xFF; p[1] = v >> 8; }

// ---- COBS -----------------------------------------------------------------
// Decodes src[0..n) into dst; returns the decoded length or -1.
int cobs_decode(const uint8_t *src, uint8_t n, uint8_t *dst) {
  uint8_t i = 0, o = 0;
  while (i < n) {
    uint8_t code = src[i++];
    if (code == 0) return -1;
    for (uint8_t k = 1; k < code; k++) {
      if (i >= n) return -1;
      dst[o++] = src[i++];
    }
    if (code != 0xFF && i < n) dst[o++] = 0;
  }
  return o;
}

// Encodes src[0..n) between two delimiters and writes it out.
void cobs_write(const uint8_t *src, uint8_t n) {
  uint8_t out[MAX_CHUNK + 2];
  uint8_t o = 2, code_at = 1, code = 1;  // packets are < 254 bytes: no 0xFF blocks
  out[0] = 0;
  for (uint8_t i = 0; i < n; i++) {
    if (src[i] == 0) {
      out[code_at] = code; code_at = o++; code = 1;
    } else {
      out[o++] = src[i]; code++;
    }
  }
  out[code_at] = code;
  out[o++] = 0;
  Serial.write(out, o);
}

void send(uint8_t type, uint16_t seq, const uint8_t *payload, uint8_t n) {
  uint8_t p[MAX_PACKET];
  p[0] = VERSION; p[1] = type; put16(p + 2, seq);
  memcpy(p + 4, payload, n);
  put16(p + 4 + n, crc16(p, 4 + n));
  cobs_write(p, 6 + n);
}

void send_error(uint16_t seq, uint8_t code, uint8_t detail) {
  uint8_t b[2] = {code, detail};
  send(T_ERROR, seq, b, 2);
}

// ---- output and sensors -----------------------------------------------------
uint16_t output_counts() {
  if (!configured) return 0;
  if (vented) return output_zero;
  uint32_t span = output_max - output_zero, fs = full_scale ? full_scale : 1;
  uint32_t c = output_zero + ((uint32_t)setpoint * span + fs / 2) / fs;
  return c > output_max ? output_max : c;
}

void drive() { analogWrite(OUT_PIN, output_counts()); }

void send_status(uint16_t seq) {
  uint8_t b[9] = {0};
  b[0] = (configured ? F_CONFIGURED : 0) | (vented ? F_VENTED : 0) | (HAS_PRESSURE ? F_HAS_PRESSURE : 0);
  put16(b + 1, vented ? 0 : setpoint);
#if HAS_PRESSURE
  int32_t raw = (int32_t)analogRead(PRESSURE_PIN) - PRESSURE_ZERO_COUNTS;  // 10-bit ADC, 1-5 V monitor
  put16(b + 3, raw <= 0 ? 0 : (uint16_t)((uint32_t)raw * PRESSURE_FULL_SCALE_CENTI_KPA / (1023 - PRESSURE_ZERO_COUNTS)));
#endif
  // b[5..9]: angle, none on this board (the camera measures it)
  send(T_STATUS, seq, b, 9);
}

// ---- one checked packet (Board::handle) -------------------------------------
void handle(const uint8_t *p, uint8_t n) {
  uint8_t type = p[1];
  uint16_t seq = get16(p + 2);
  const uint8_t *pl = p + 4;
  uint8_t len = n - 6;
  uint8_t want;
  switch (type) {
    case T_CONFIG: want = 8; break;
    case T_SETPOINT: want = 2; break;
    case T_HEARTBEAT: want = 0; break;
    case T_BEGIN: want = 8; break;
    default:
      if (p[0] != VERSION) return send_error(seq, E_VERSION, VERSION);
      return send_error(seq, E_UNKNOWN_TYPE, type);
  }
  if (p[0] != VERSION) return send_error(seq, E_VERSION, VERSION);
  if (len != want) return send_error(seq, E_BAD_LENGTH, type);
  if (type == T_CONFIG) {
    uint16_t vt = get16(pl), fs = get16(pl + 2), mx = get16(pl + 4), z = get16(pl + 6);
    if (vt < 10 || vt > 10000 || fs == 0 || mx <= z) return send_error(seq, E_BAD_CONFIG, 0);
    vent_timeout_ms = vt; full_scale = fs; output_max = mx; output_zero = z;
    configured = true;
  } else if (type == T_SETPOINT) {
    if (!configured) return send_error(seq, E_NOT_CONFIGURED, 0);
    uint16_t sp = get16(pl);
    if (sp > full_scale) return send_error(seq, E_OUT_OF_RANGE, 0);
    setpoint = sp;
    vented = false;
  }
  // HEARTBEAT and BEGIN change nothing on a real board
  last_valid_ms = millis();
  drive();
  send_status(seq);
}

// ---- the vent rule (Board::tick) ---------------------------------------------
void tick() {
  if (configured && !vented && (uint32_t)(millis() - last_valid_ms) > vent_timeout_ms) {
    vented = true;
    setpoint = 0;
    drive();
    digitalWrite(LED_PIN, LOW);
  }
}

// ---- the streaming decoder (link/src/frame.rs Decoder) -----------------------
static uint8_t chunk[MAX_CHUNK + 2];
static uint8_t chunk_len = 0;
static bool overlong = false;

void on_byte(uint8_t b) {
  if (b != 0) {
    if (overlong) return;
    if (chunk_len == sizeof(chunk)) { overlong = true; chunk_len = 0; return; }
    chunk[chunk_len++] = b;
    return;
  }
  uint8_t n = chunk_len;
  bool skip = overlong || n == 0 || n > MAX_CHUNK;
  chunk_len = 0;
  overlong = false;
  if (skip) return;
  uint8_t p[MAX_CHUNK];
  int m = cobs_decode(chunk, n, p);
  if (m < 6 || m > MAX_PACKET) return;                           // garbage: no answer
  if (crc16(p, m - 2) != get16(p + m - 2)) return;                 // bad checksum: no answer
  digitalWrite(LED_PIN, HIGH);
  handle(p, (uint8_t)m);
}

// ---- the test vectors of PROTOCOL.md --------------------------------------------
bool selftest() {
  static const uint8_t sp_wire[] = {0x09, 0x01, 0x02, 0x02, 0x01, 0xC4, 0x09, 0xD2, 0x9E};
  static const uint8_t hb_packet[] = {0x01, 0x03, 0x00, 0x00};
  uint8_t p[MAX_CHUNK];
  if (crc16((const uint8_t *)"123456789", 9) != 0x29B1) return false;
  if (crc16(hb_packet, 4) != 0xAB24) return false;
  int m = cobs_decode(sp_wire, sizeof(sp_wire), p);
  if (m != 8 || get16(p + 2) != 0x0102 || get16(p + 4) != 2500 || crc16(p, 6) != get16(p + 6)) return false;
  // 25.00 kPa of 100.00 on 12 bits is 1024 counts
  uint32_t c = (2500UL * 4095 + 5000) / 10000;
  return c == 1024;
}

void setup() {
  pinMode(LED_PIN, OUTPUT);
  pinMode(OUT_PIN, OUTPUT);
  analogWrite(OUT_PIN, 0);  // vented until configured
  if (!selftest()) {
    for (;;) { digitalWrite(LED_PIN, millis() / 100 % 2); }  // fast blink: broken build, output stays 0
  }
  Serial.begin(BAUD);
}

void loop() {
  while (Serial.available() > 0) on_byte((uint8_t)Serial.read());
  tick();
}
