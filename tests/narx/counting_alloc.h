/* A counting allocator for the no-allocation checks of the narx tests: link with
 * -Wl,--wrap=malloc,--wrap=calloc,--wrap=realloc and read `allocations` around a
 * step. Included by exactly one file per test executable. */
#ifndef PEA_COUNTING_ALLOC_H
#define PEA_COUNTING_ALLOC_H

#include <stddef.h>

void *__real_malloc(size_t n);
void *__real_calloc(size_t n, size_t s);
void *__real_realloc(void *p, size_t n);
static long allocations;
void *__wrap_malloc(size_t n);
void *__wrap_calloc(size_t n, size_t s);
void *__wrap_realloc(void *p, size_t n);
void *__wrap_malloc(size_t n)
{
    allocations++;
    return __real_malloc(n);
}
void *__wrap_calloc(size_t n, size_t s)
{
    allocations++;
    return __real_calloc(n, s);
}
void *__wrap_realloc(void *p, size_t n)
{
    allocations++;
    return __real_realloc(p, n);
}

#endif
