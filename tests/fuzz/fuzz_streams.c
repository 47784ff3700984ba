/* The logger's drop accounting reads fingerprint, seq and source_id from raw
 * payloads of any channel: arbitrary payloads on a handful of channels. */
#include <stddef.h>
#include <stdint.h>

#include "streams.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    static const char *const channels[] = {"PEA_SENSOR", "PEA_COMMAND", "X", ""};
    stream_table_t *t = stream_table_create(4);
    /* Split the input into messages: a length byte, then that many bytes. */
    size_t at = 0;
    while (at < size) {
        size_t len = data[at++];
        if (len > size - at)
            len = size - at;
        stream_table_observe(t, channels[len % 4], data + at, len);
        at += len;
    }
    stream_table_destroy(t);
    return 0;
}
