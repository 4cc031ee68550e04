// avr_board: runs the firmware's AVR image (firmware/build.sh) in simavr as
// an Arduino Uno whose USB serial is a pseudo-terminal, so that the server's
// serial backend talks to the real firmware binary as it would to a board.
//
//   avr_board FIRMWARE.elf LINK_PATH
//
// LINK_PATH becomes a symlink to the pseudo-terminal's slave (a stable
// device path, like /dev/serial/by-id/...); "ready <slave>" on stdout says
// the board runs. The emulation is paced to the wall clock (16 MHz of AVR
// cycles per second of real time), so the firmware's millis() and its vent
// rule keep real time; a host too slow to keep up is reported on stderr.
//
// The regulator is emulated too, ideally: the set-point the firmware drives
// on OUT_PIN 9 (Timer1's OC1A, 8-bit PWM) becomes the pressure, and the
// regulator's 1-5 V monitor output (1 V at 0 kPa, 5 V at full scale) is what
// the ADC reads on PRESSURE_PIN A1. So the firmware's pressure read-back in
// STATUS is its own output, measured. Every change of the output is printed
// as "output <counts of 255> at <ms> ms, last byte in at <ms> ms" (0 while
// the pin is low, 255 while high; times on the board's own clock, cycles
// since reset, so that the vent rule can be checked whatever the host's load).
//
// Built by tests/tests/e2e/firmware_avr.rs with the system's C compiler against
// Debian's libsimavr-dev: cc avr_board.c -I/usr/include/simavr -lsimavr.
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <sched.h>
#include <signal.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include "avr_adc.h"
#include "avr_uart.h"
#include "sim_avr.h"
#include "sim_elf.h"
#include "sim_irq.h"

// ATmega328P data-space addresses of the registers the output is read from.
#define REG_PORTB 0x25
#define REG_TCCR1A 0x80
#define REG_OCR1AL 0x88
#define REG_OCR1AH 0x89
#define BIT_COM1A1 0x80
#define BIT_PB1 0x02 // digital pin 9

static avr_t *avr;
static int master = -1;
static int xon = 1;
// bytes from the host waiting for room in the UART's receive FIFO
static uint8_t inq[4096];
static size_t inq_head = 0, inq_len = 0;
static avr_cycle_count_t last_rx_cycle = 0;

static uint64_t now_ns(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return (uint64_t)t.tv_sec * 1000000000ull + (uint64_t)t.tv_nsec;
}

// The output as counts of 255: the PWM duty while Timer1 drives the pin,
// else the pin's level (analogWrite(0) and analogWrite(255) write the pin).
static int output_counts(void) {
  if (avr->data[REG_TCCR1A] & BIT_COM1A1) {
    int ocr = avr->data[REG_OCR1AL] | (avr->data[REG_OCR1AH] << 8);
    // above the 8-bit TOP the compare never matches: the pin stays high
    return ocr > 255 ? 255 : ocr;
  }
  return (avr->data[REG_PORTB] & BIT_PB1) ? 255 : 0;
}

// A conversion starts: the monitor voltage of the pressure the output sets.
static void on_adc_trigger(struct avr_irq_t *irq, uint32_t value, void *param) {
  (void)irq;
  (void)value;
  (void)param;
  uint32_t mv = 1000 + (uint32_t)output_counts() * 4000 / 255;
  avr_raise_irq(avr_io_getirq(avr, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_ADC1), mv);
}

// A byte the firmware sent: to the host. The master is non-blocking; a
// full pseudo-terminal (nobody reading) drops bytes as a USB serial would.
static void on_uart_out(struct avr_irq_t *irq, uint32_t value, void *param) {
  (void)irq;
  (void)param;
  uint8_t b = (uint8_t)value;
  if (write(master, &b, 1) < 0 && errno != EAGAIN && errno != EIO) perror("avr_board: write");
}

static void on_xon(struct avr_irq_t *irq, uint32_t value, void *param) {
  (void)irq;
  (void)value;
  (void)param;
  xon = 1;
}

static void on_xoff(struct avr_irq_t *irq, uint32_t value, void *param) {
  (void)irq;
  (void)value;
  (void)param;
  xon = 0;
}

static volatile sig_atomic_t stop = 0;
static void on_signal(int sig) {
  (void)sig;
  stop = 1;
}

static int open_pty(const char *link) {
  int m = posix_openpt(O_RDWR | O_NOCTTY | O_NONBLOCK);
  if (m < 0 || grantpt(m) < 0 || unlockpt(m) < 0) return -1;
  const char *slave = ptsname(m);
  if (!slave) return -1;
  // held open (and raw) so that the master works while the host reconnects
  int s = open(slave, O_RDWR | O_NOCTTY);
  if (s < 0) return -1;
  struct termios t;
  if (tcgetattr(s, &t) < 0) return -1;
  cfmakeraw(&t);
  if (tcsetattr(s, TCSANOW, &t) < 0) return -1;
  char tmp[4096];
  snprintf(tmp, sizeof tmp, "%s.tmp%d", link, (int)getpid());
  unlink(tmp);
  if (symlink(slave, tmp) < 0 || rename(tmp, link) < 0) return -1;
  printf("ready %s\n", slave);
  fflush(stdout);
  return m;
}

int main(int argc, char **argv) {
  if (argc != 3) {
    fprintf(stderr, "usage: %s FIRMWARE.elf LINK_PATH\n", argv[0]);
    return 2;
  }
  elf_firmware_t fw;
  memset(&fw, 0, sizeof fw);
  if (elf_read_firmware(argv[1], &fw) != 0) {
    fprintf(stderr, "avr_board: cannot read %s\n", argv[1]);
    return 1;
  }
  // the Uno; the ELF carries no simavr section naming it
  if (!fw.mmcu[0]) strcpy(fw.mmcu, "atmega328p");
  if (!fw.frequency) fw.frequency = 16000000;
  avr = avr_make_mcu_by_name(fw.mmcu);
  if (!avr) {
    fprintf(stderr, "avr_board: simavr has no core %s\n", fw.mmcu);
    return 1;
  }
  avr_init(avr);
  avr_load_firmware(avr, &fw);
  avr->vcc = avr->avcc = avr->aref = 5000; // a 5 V board: analogRead's reference is AVcc

  // the UART's bytes go to the pseudo-terminal, not simavr's console
  uint32_t flags = 0;
  avr_ioctl(avr, AVR_IOCTL_UART_GET_FLAGS('0'), &flags);
  flags &= ~AVR_UART_FLAG_STDIO;
  avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
  avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT), on_uart_out, NULL);
  avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XON), on_xon, NULL);
  avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XOFF), on_xoff, NULL);
  avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_OUT_TRIGGER), on_adc_trigger, NULL);
  avr_irq_t *uart_in = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);

  // A board is a CPU of its own: on a loaded host the emulation asks for a
  // real-time priority (it sleeps whenever it is ahead of the clock, about
  // three quarters of the time), else a higher nice level, else runs as is.
  struct sched_param sp = {.sched_priority = 10};
  if (sched_setscheduler(0, SCHED_FIFO, &sp) != 0 && nice(-10) == -1)
    fprintf(stderr, "avr_board: no raised priority (%s): on a loaded host the board may fall behind the clock\n", strerror(errno));

  signal(SIGINT, on_signal);
  signal(SIGTERM, on_signal);
  master = open_pty(argv[2]);
  if (master < 0) {
    perror("avr_board: pseudo-terminal");
    return 1;
  }

  const uint64_t t0 = now_ns(), c0 = avr->cycle;
  int last_output = -1;
  uint64_t behind_reported = 0;
  while (!stop) {
    // a slice of instructions, then the host's side
    for (int i = 0; i < 2000; i++) {
      int state = avr_run(avr);
      if (state == cpu_Done || state == cpu_Crashed) {
        fprintf(stderr, "avr_board: the firmware stopped (state %d)\n", state);
        return 1;
      }
    }
    if (inq_len < sizeof inq) {
      uint8_t buf[256];
      size_t room = sizeof inq - inq_len;
      ssize_t n = read(master, buf, room < sizeof buf ? room : sizeof buf);
      for (ssize_t k = 0; k < n; k++) inq[(inq_head + inq_len++) % sizeof inq] = buf[k];
    }
    while (xon && inq_len > 0) {
      last_rx_cycle = avr->cycle;
      avr_raise_irq(uart_in, inq[inq_head]);
      inq_head = (inq_head + 1) % sizeof inq;
      inq_len--;
    }
    int out = output_counts();
    if (out != last_output) {
      unsigned long long per_ms = fw.frequency / 1000;
      printf("output %d at %llu ms, last byte in at %llu ms\n", out, (unsigned long long)avr->cycle / per_ms, (unsigned long long)last_rx_cycle / per_ms);
      fflush(stdout);
      last_output = out;
    }
    // real time: the board may not run ahead of the clock
    uint64_t sim_ns = (avr->cycle - c0) * 1000000000ull / fw.frequency;
    uint64_t wall_ns = now_ns() - t0;
    if (sim_ns > wall_ns + 200000) {
      uint64_t ahead = sim_ns - wall_ns;
      struct timespec d = {0, (long)(ahead < 999999999ull ? ahead : 999999999ull)};
      nanosleep(&d, NULL);
    } else if (wall_ns > sim_ns + 50000000ull && wall_ns - behind_reported > 1000000000ull) {
      fprintf(stderr, "avr_board: the emulation is %.0f ms behind the clock\n", (wall_ns - sim_ns) / 1e6);
      behind_reported = wall_ns;
    }
  }
  unlink(argv[2]);
  return 0;
}
