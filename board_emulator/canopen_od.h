/* canopen_od: the object dictionary of the emulated CiA 401 module, one row per
 * (index, sub-index), sorted. The table is generated at build time from
 * config/canopen/pea_cia401.eds (canopen_od.py, python-canopen's EDS reader), so the
 * device serves exactly what its EDS tells a master. Values live in the node
 * (canopen.h); this is the type, access and default of each. */
#ifndef PEA_CANOPEN_OD_H
#define PEA_CANOPEN_OD_H

#include <stdbool.h>
#include <stdint.h>

typedef enum { CANOPEN_U8, CANOPEN_U16, CANOPEN_U32, CANOPEN_I8, CANOPEN_I16, CANOPEN_I32 } canopen_type_t;
/* CiA 306 access types; rww: read-write, mappable into an RPDO (a process output);
 * rwr: read-write, mappable into a TPDO (a process input). */
typedef enum { CANOPEN_RO, CANOPEN_CONST, CANOPEN_RW, CANOPEN_RWW, CANOPEN_RWR, CANOPEN_WO } canopen_access_t;

typedef struct {
    uint16_t index;
    uint8_t sub;
    canopen_type_t type;
    canopen_access_t access;
    bool pdo_mappable;
    bool plus_node_id;    /* the EDS default is "$NODEID+value" */
    uint32_t default_value; /* the raw bits, little end first on the wire */
    int64_t min, max;       /* the EDS's LowLimit/HighLimit, else the type's range */
} canopen_od_entry_t;

extern const canopen_od_entry_t canopen_od_table[];
extern const int canopen_od_entries;

/* Bytes of a value of type t (1, 2 or 4). */
static inline int canopen_type_size(canopen_type_t t)
{
    return t == CANOPEN_U8 || t == CANOPEN_I8 ? 1 : t == CANOPEN_U16 || t == CANOPEN_I16 ? 2 : 4;
}

#endif
