// Runs firmware/helilab_2dof/helilab_2dof.ino on a Linux host (see Arduino.h here).
// Build: g++ -std=c++11 -I firmware/host firmware/host/host_main.cpp -o helilab_2dof_host
// stdin/stdout carry the serial protocol; stderr logs "PWM pin duty" and, at end of input,
// "FINAL pwm9 pwm10".
#include "Arduino.h"

#include <fcntl.h>
#include <time.h>
#include <unistd.h>

#include "../helilab_2dof/helilab_2dof.ino"

HostSerial Serial;
static uint64_t boot_ns;
static int pending = -1;
static bool eof = false;
static int pwm[64];

static uint64_t now_ns() {
  timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (uint64_t)ts.tv_sec * 1000000000ull + (uint64_t)ts.tv_nsec;
}

uint32_t micros() { return (uint32_t)((now_ns() - boot_ns) / 1000u); }
uint32_t millis() { return (uint32_t)((now_ns() - boot_ns) / 1000000u); }
void pinMode(uint8_t, uint8_t) {}
void digitalWrite(uint8_t, uint8_t) {}
void analogWrite(uint8_t pin, int duty) {
  pwm[pin] = duty;
  fprintf(stderr, "PWM %u %d\n", pin, duty);
}
int analogRead(uint8_t pin) { return pin == A0 ? 300 : 700; }

void HostSerial::begin(long) { fcntl(0, F_SETFL, fcntl(0, F_GETFL) | O_NONBLOCK); }
int HostSerial::available() {
  if (pending < 0 && !eof) {
    unsigned char c;
    ssize_t n = ::read(0, &c, 1);
    if (n == 1) pending = c;
    else if (n == 0) eof = true;
  }
  return pending >= 0;
}
int HostSerial::read() {
  int c = pending;
  pending = -1;
  return c;
}
size_t HostSerial::print(const char *s) { return fwrite(s, 1, strlen(s), stdout); }
size_t HostSerial::write(char c) {
  fputc(c, stdout);
  if (c == '\n') fflush(stdout);
  return 1;
}

int main() {
  boot_ns = now_ns();
  setup();
  while (!eof) {
    loop();
    usleep(20);
  }
  fprintf(stderr, "FINAL %d %d\n", pwm[9], pwm[10]);
  return 0;
}
