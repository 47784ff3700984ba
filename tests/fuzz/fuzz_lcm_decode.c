/* The pea message decoders the nodes' loop paths run on network input, on
 * arbitrary bytes: the fixed-size types (no strings, no arrays). The first byte
 * picks the type; decode must reject or accept without reading out of bounds.
 *
 * Not fuzzed here yet: the types with strings or arrays (heartbeat, event, param,
 * logger_status). Fuzzing found that lcm-gen 1.5.3's C decoders leak what they
 * allocated when a later field fails, malloc an attacker-given length, and leave
 * arrays uninitialised so their cleanup frees garbage: those types need a bounds
 * check before decode (the hardening issue). */
#include <stddef.h>
#include <stdint.h>

#include <pea/pea_bridge_status_t.h>
#include <pea/pea_command_t.h>
#include <pea/pea_controller_status_t.h>
#include <pea/pea_plant_truth_t.h>
#include <pea/pea_reference_t.h>
#include <pea/pea_sensor_t.h>

#define TRY(type)                                                    \
    do {                                                             \
        type m;                                                      \
        if (type##_decode(data, 0, (int)size, &m) >= 0)              \
            type##_decode_cleanup(&m);                               \
    } while (0)

int LLVMFuzzerTestOneInput(const uint8_t *bytes, size_t n);
int LLVMFuzzerTestOneInput(const uint8_t *bytes, size_t n)
{
    if (n < 1 || n > (1u << 20))
        return 0;
    const uint8_t *data = bytes + 1;
    size_t size = n - 1;
    switch (bytes[0] % 6) {
    case 0: TRY(pea_sensor_t); break;
    case 1: TRY(pea_command_t); break;
    case 2: TRY(pea_reference_t); break;
    case 3: TRY(pea_plant_truth_t); break;
    case 4: TRY(pea_controller_status_t); break;
    default: TRY(pea_bridge_status_t); break;
    }
    return 0;
}
