/* STM32F405RG: 1 MiB of flash at 0x0800_0000 (aliased at 0 when booting from flash),
   128 KiB of SRAM (SRAM1 + SRAM2) at 0x2000_0000. The 64 KiB of CCM RAM at 0x1000_0000
   is left unused (no DMA reaches it). */
MEMORY
{
  FLASH : ORIGIN = 0x08000000, LENGTH = 1024K
  RAM   : ORIGIN = 0x20000000, LENGTH = 128K
}
