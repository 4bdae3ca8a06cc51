// Host stand-in for <avr/wdt.h> (no hardware watchdog on the host).
#pragma once
#define WDTO_250MS 4
static inline void wdt_enable(int) {}
static inline void wdt_disable() {}
static inline void wdt_reset() {}
