// Host (Linux) stand-in for the Arduino core, to run the sketch against helilab's tests:
// Serial = stdin/stdout, micros()/millis() = monotonic clock, analogRead = fixed levels,
// analogWrite/digitalWrite logged to stderr. Not part of the firmware.
#pragma once
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define HIGH 1
#define LOW 0
#define OUTPUT 1
#define A0 14
#define A1 15

uint32_t micros();
uint32_t millis();
void pinMode(uint8_t pin, uint8_t mode);
void digitalWrite(uint8_t pin, uint8_t level);
void analogWrite(uint8_t pin, int duty);
int analogRead(uint8_t pin);

struct HostSerial {
  void begin(long baud);
  int available();
  int read();
  size_t print(const char *s);
  size_t write(char c);
};
extern HostSerial Serial;
