/* Every pea message decoder the nodes run on network input, behind pea_wire's
 * check, on arbitrary bytes. The first byte picks the type. Fuzzing found that
 * lcm-gen 1.5.3's C decoders alone leak what they allocated when a later field
 * fails, malloc an attacker-given length, and free uninitialised array slots in
 * cleanup; pea_wire (lcmtypes/pea_wire.h) is what makes them safe, and this target
 * also checks its promise: whatever pea_wire accepts, the decoder decodes. */
#include <stddef.h>
#include <stdint.h>

#include <pea/pea_bridge_status_t.h>
#include <pea/pea_command_t.h>
#include <pea/pea_controller_status_t.h>
#include <pea/pea_event_t.h>
#include <pea/pea_heartbeat_t.h>
#include <pea/pea_logger_status_t.h>
#include <pea/pea_param_t.h>
#include <pea/pea_plant_truth_t.h>
#include <pea/pea_reference_t.h>
#include <pea/pea_sensor_t.h>

#include "pea_wire.h"

/* Accepted by pea_wire => decodes; then released. Rejected => never decoded. */
#define TRY(type)                                                                  \
    do {                                                                           \
        type m;                                                                    \
        if (pea_wire_is(data, (int)size, __##type##_get_hash())) {                 \
            if (type##_decode(data, 0, (int)size, &m) < 0)                         \
                __builtin_trap(); /* pea_wire accepted what decode refuses */      \
            type##_decode_cleanup(&m);                                             \
        }                                                                          \
    } while (0)

int LLVMFuzzerTestOneInput(const uint8_t *bytes, size_t n);
int LLVMFuzzerTestOneInput(const uint8_t *bytes, size_t n)
{
    if (n < 1 || n > (1u << 16))
        return 0;
    const uint8_t *data = bytes + 1;
    size_t size = n - 1;
    switch (bytes[0] % 10) {
    case 0: TRY(pea_sensor_t); break;
    case 1: TRY(pea_command_t); break;
    case 2: TRY(pea_reference_t); break;
    case 3: TRY(pea_plant_truth_t); break;
    case 4: TRY(pea_controller_status_t); break;
    case 5: TRY(pea_bridge_status_t); break;
    case 6: TRY(pea_heartbeat_t); break;
    case 7: TRY(pea_param_t); break;
    case 8: TRY(pea_event_t); break;
    default: TRY(pea_logger_status_t); break;
    }
    return 0;
}
