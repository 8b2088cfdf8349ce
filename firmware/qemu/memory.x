/* QEMU mps2-an386 (Cortex-M4 with FPU): 4 MiB code memory at 0, 4 MiB SRAM. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4096K
  RAM   : ORIGIN = 0x20000000, LENGTH = 4096K
}
