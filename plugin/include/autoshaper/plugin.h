/* autoshaper plugin: the C ABI a CAN motion host loads with dlopen.
 *
 * Valid C (C99) and C++. The library exports exactly one symbol, autoshaper_plugin_entry();
 * everything else is reached through the table it returns.
 *
 * Threads. The host has one real-time thread (the cycle) and any number of non-real-time
 * threads. Each function below says which may call it:
 *   [any]  any thread, but not concurrently with destroy() on the same instance;
 *   [ctl]  a non-real-time control thread; calls on one instance are serialized by the host;
 *   [rt]   the real-time cycle thread only, between activate() and deactivate(): bounded
 *          time, no allocation, no locks, no system calls, never throws, never blocks.
 *
 * Units. Positions (target, measurement, shaped target) are the drive's position units
 * (counts, e.g. 0x607A / 0x6064) as doubles; the configuration's counts_per_unit converts them
 * for reports. Times are nanoseconds on the host's clock (CLOCK_MONOTONIC or the CAN receive
 * timestamps, consistently) and seconds in the configuration.
 *
 * Time of a measurement. A synchronous TPDO carries values the drive latched at the SYNC that
 * triggered it: a measurement's timestamp_ns is that SYNC's time (its transmit timestamp, plus
 * the drive's constant latch offset), not the TPDO's receive time, whose bus and adapter
 * jitter reads as position error at speed. Only without SYNC is the receive time the best
 * estimate. The plugin fits the decays at these times.
 *
 * Versioning. A host passes the ABI major it was built against; the entry returns NULL when it
 * differs. Minor versions only append fields to the table; a host checks struct_size before
 * using a field added after the version it knows.
 */
#ifndef AUTOSHAPER_PLUGIN_H
#define AUTOSHAPER_PLUGIN_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define AUTOSHAPER_ABI_MAJOR 1u
#define AUTOSHAPER_ABI_MINOR 1u

#if defined(AUTOSHAPER_BUILDING_PLUGIN)
#define AUTOSHAPER_EXPORT __attribute__((visibility("default")))
#else
#define AUTOSHAPER_EXPORT
#endif

typedef struct autoshaper_instance autoshaper_instance;

/* Return codes of every function that returns int. */
enum autoshaper_result {
  AUTOSHAPER_OK = 0,
  AUTOSHAPER_INVALID_ARGUMENT = 1, /* a NULL pointer, an unknown command, a bad value */
  AUTOSHAPER_NO_SUCH_AXIS = 2,     /* axis index >= the configured number of axes */
  AUTOSHAPER_WRONG_STATE = 3,      /* e.g. process() before activate() */
  AUTOSHAPER_BUFFER_TOO_SMALL = 4, /* *needed says how large it must be */
  AUTOSHAPER_INTERNAL_ERROR = 5
};

/* Flags of a measurement. */
#define AUTOSHAPER_MEASUREMENT_FRESH 0x1u /* received since the previous cycle */

/* ABI 1.1: most measurements process_measurements() takes in one call. */
#define AUTOSHAPER_MAX_MEASUREMENTS_PER_CYCLE 64u

typedef struct autoshaper_measurement {
  double position;      /* measured (load-side) position, drive units */
  int64_t timestamp_ns; /* when it was sampled: its SYNC's time (see "Time of a measurement") */
  uint32_t flags;       /* AUTOSHAPER_MEASUREMENT_* */
  uint32_t reserved;    /* zero */
} autoshaper_measurement;

/* Commands for command(). */
enum autoshaper_command {
  AUTOSHAPER_COMMAND_REIDENTIFY = 1, /* drop the tracked estimate and identify afresh */
  AUTOSHAPER_COMMAND_FREEZE = 2,     /* keep the current shaper; argument "on" or "off" */
  AUTOSHAPER_COMMAND_ROLL_BACK = 3,  /* return to the last shaper verified good */
  AUTOSHAPER_COMMAND_RESET = 4,      /* back to the configured initial shaper, estimate dropped */
  AUTOSHAPER_COMMAND_SET_MODE = 5    /* argument "auto", "recommend" or "fixed" */
};

typedef struct autoshaper_plugin_api {
  uint32_t abi_major;   /* AUTOSHAPER_ABI_MAJOR */
  uint32_t abi_minor;   /* AUTOSHAPER_ABI_MINOR */
  uint32_t struct_size; /* sizeof(autoshaper_plugin_api) of the plugin */
  uint32_t reserved;
  const char* name;     /* "autoshaper" */
  const char* version;  /* semantic version of the plugin, e.g. "0.1.0" */

  /* [ctl] Creates an instance from a JSON configuration (see docs/plugin.md). On failure
   * returns NULL and writes a NUL-terminated message naming the bad field into error (when
   * error_size > 0). Allocates everything the real-time path will need. */
  autoshaper_instance* (*create)(const char* config_json, char* error, size_t error_size);

  /* [ctl] Stops the worker if running and frees the instance. NULL is ignored. */
  void (*destroy)(autoshaper_instance* instance);

  /* [ctl] Prepares for a cycle of cycle_period_s seconds and starts the worker thread. The
   * shapers are placed on this cycle. */
  int (*activate)(autoshaper_instance* instance, double cycle_period_s, char* error,
                  size_t error_size);

  /* [ctl] Stops the worker. process() may not be called until the next activate(). */
  int (*deactivate)(autoshaper_instance* instance);

  /* [rt] One cycle of one axis: shapes `target` (drive units) into *shaped_target and hands
   * the cycle's data to the worker. `measurement` may be NULL (none this cycle). A NaN or
   * infinite target or measurement is ignored and counted; *shaped_target is always finite
   * (on a bad target it holds the previous shaped target). Before the axis's first finite
   * target there is nothing to hold: a bad target returns AUTOSHAPER_INVALID_ARGUMENT and
   * leaves *shaped_target as it was. */
  int (*process)(autoshaper_instance* instance, uint32_t axis, int64_t cycle_time_ns,
                 double target, const autoshaper_measurement* measurement,
                 double* shaped_target);

  /* [any] Status of all axes as one JSON object (NUL-terminated). If size is too small,
   * returns AUTOSHAPER_BUFFER_TOO_SMALL with *needed set (needed may be NULL). */
  int (*status_json)(autoshaper_instance* instance, char* buffer, size_t size, size_t* needed);

  /* [ctl] Takes events logged since the last call, as JSON lines, into buffer (NUL-
   * terminated; whole lines only). *written is the byte count. Returns BUFFER_TOO_SMALL with
   * *written = 0 when not even one line fits. */
  int (*take_events)(autoshaper_instance* instance, char* buffer, size_t size, size_t* written);

  /* [ctl] A command for one axis (AUTOSHAPER_COMMAND_*), with an optional argument string. */
  int (*command)(autoshaper_instance* instance, uint32_t axis, int command, const char* argument,
                 char* error, size_t error_size);

  /* [any] Number of configured axes. */
  uint32_t (*axis_count)(const autoshaper_instance* instance);

  /* ---- ABI 1.1 (present when struct_size >= offsetof(autoshaper_plugin_api,
   * process_measurements) + sizeof(void*)) ---- */

  /* [rt] As process(), with every measurement received since the previous cycle: `count`
   * (0..AUTOSHAPER_MAX_MEASUREMENTS_PER_CYCLE) of them in `measurements`, oldest first, each
   * with its own sampling time (replies to two SYNCs that arrive in one cycle are two
   * measurements with two SYNC times). All of them reach the tuning worker; process() can
   * hand over one per cycle only. Same real-time guarantees as process(). */
  int (*process_measurements)(autoshaper_instance* instance, uint32_t axis,
                              int64_t cycle_time_ns, double target,
                              const autoshaper_measurement* measurements, uint32_t count,
                              double* shaped_target);
} autoshaper_plugin_api;

/* The one exported symbol. Returns NULL when host_abi_major != AUTOSHAPER_ABI_MAJOR. */
AUTOSHAPER_EXPORT const autoshaper_plugin_api* autoshaper_plugin_entry(uint32_t host_abi_major);

typedef const autoshaper_plugin_api* (*autoshaper_plugin_entry_fn)(uint32_t host_abi_major);
#define AUTOSHAPER_PLUGIN_ENTRY_SYMBOL "autoshaper_plugin_entry"

#ifdef __cplusplus
}
#endif

#endif /* AUTOSHAPER_PLUGIN_H */
